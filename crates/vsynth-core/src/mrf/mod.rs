//! Markov random fields solved by min-sum loopy belief propagation (shared by thesis §3.4.2 and §4.3.3/§4.3.5).
