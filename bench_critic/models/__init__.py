"""Learned models: the transition network (single, ensemble, MC-dropout) and the failure classifier."""
