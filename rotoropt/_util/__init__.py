"""Layer 0: helpers with no physics in them (argument checks, memoising, C code generation,
fast Function calls, BLAS threads, atomic output files). Private: not part of the API."""
