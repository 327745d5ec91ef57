"""The tasks: FetchPush, letter writing (Character Trajectories), the UR5e arm, a synthetic point mass."""
