//! Non-linear least squares: Levenberg–Marquardt, dense and sparse (thesis §4.3.2.4).
