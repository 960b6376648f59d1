//! Static background estimation (thesis §4.3.3).
