//! Frame registration (thesis §4.3.2).
