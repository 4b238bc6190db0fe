"""Critics: predicted error of the transition model's open-loop rollouts."""
