"""Built-in methods. Each module registers itself with ``study.registry.register`` on import.

Imported by name, never discovered by scanning: add a new built-in method to this list.
"""

# isort: off
import envs  # noqa: F401 - first: it sets the compiled-code cache folder (envs._numba_cache)

# isort: on
from agents import (  # noqa: F401
    cma_es,
    cosyne,
    memory_controller,
    neat_agent,
    q_mlp,
    random_agent,
    rwg,
    sarsa_caba,
    sarsa_cmac,
    sarsa_mlp,
    sb3_agents,
    sb3_limits,  # their parameters' ranges, kept out of sb3_agents (whose source is in every key)
    vaps,
)
