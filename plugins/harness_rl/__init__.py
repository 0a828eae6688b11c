"""The paper's learned single-agent planner: its networks (``nets``, torch) and
its training environment (``env``, numpy only)."""
