"""What every layer shares and that holds no physics: bounded caches
(:mod:`~flexitraj.common.cache`), C compilation of generated functions
(:mod:`~flexitraj.common.compiled`) and the cubic Hermite basis
(:mod:`~flexitraj.common.hermite`)."""
