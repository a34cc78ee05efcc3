"""Planning: the hybrid planner, its trajectory generators and primitives, the swing's design, the dynamics
checks and the typed refusals. Importing it loads neither pandas nor the vision package (a test keeps it so)."""
