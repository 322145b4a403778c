"""The simulator process (``vinenav sim run``): the simulated vineyard of ``vinenav.sim`` on the bus."""
