//! Gradient-domain (Poisson) image reconstruction (thesis §4.3.3, §4.3.7).
