"""Planning: problems (goal, obstacles, workspace), costs, and the asymptotically optimal tree planner."""
