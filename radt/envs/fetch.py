"""FetchReachObstacle's registry entry (the env itself: fetch_obstacle.py, built only when made)."""

from __future__ import annotations

from radt.envs import Drawing, EnvEntry, ReachAvoidSpec, f32, register

# Bounds measured from random-policy data (see tests/envs): they only have to cover the states a
# policy sees, since a box's free dimensions are set to them.
SPEC = ReachAvoidSpec(
    name="fetch",
    env_id="radt/FetchReachObstacle-v0",
    state_dim=10,
    action_dim=4,
    discrete=False,
    # grip_pos(3), gripper_state(2), grip_velp(3), gripper_vel(2)
    state_low=f32(0.9, 0.2, 0.3, -0.05, -0.05, -0.1, -0.1, -0.1, -0.1, -0.1),
    state_high=f32(1.7, 1.25, 1.05, 0.05, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1),
    box_dims=(0, 1, 2),
    max_episode_steps=50,
    suite_key="box_width",
    suite_values=(0.16, 0.18, 0.20, 0.22, 0.24),
    suite_label="Box Width",
    default_steps=2_000_000,
    success_distance=0.05,
    fixed_start=True,
)

ENTRY = register(
    EnvEntry(
        spec=SPEC,
        entry_point="radt.envs.fetch_obstacle:FetchReachObstacleEnv",
        paper_sampler="contour",  # appendix C: the hull nooks of the gripper's paths
        baseline_regions="box",
        # the arm's meshes off the MuJoCo model, the env's own avoid-box geoms left out (each prompt's
        # boxes are drawn instead); the camera in metres, FetchReach's world frame
        drawing=Drawing(
            view="3d",
            dims=(0, 1, 2),
            static="mujoco_bodies",
            exclude_geoms="box_geom_ids",
            # close enough that the task (start, goal, a 0.16 box) fills the view, from the front-right
            # and above so the arm does not stand between the camera and the box
            eye=((1.95, 1.25, 0.95), (1.3, 0.75, 0.5)),
        ),
    )
)
