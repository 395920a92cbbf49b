"""Where episodes start: the level start, the frontier archive of save states (Go-Explore's
return-then-explore, ``frontier``) and the backward curriculum over a demonstration (Salimans & Chen
2018, ``backward``). Host-side numpy: no JAX."""
