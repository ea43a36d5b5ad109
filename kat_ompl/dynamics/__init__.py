"""Dynamics: rotations, the quadrotor model, controllers, rollouts, S_holo*, and the OMPL spaces and propagator."""
