"""FetchReachObstacle's registry entry (the env itself: fetch_obstacle.py, built only when made)."""

from __future__ import annotations

from radt.envs import Drawing, EnvEntry, PaperTable, ReachAvoidSpec, f32, register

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

# The paper's Table 1: {method: {box width: (MNC, MNC std, SR, SR std)}}; zero-shot (blue): the widths
# past the 0.16 its RADT saw in training
PAPER_TABLE = PaperTable(
    kind="fetch-widths",
    title="FetchReachObstacle (Table 1)",
    results={
        "radt": {
            0.16: (0.049, 0.016, 0.989, 0.01),
            0.18: (0.107, 0.018, 0.978, 0.009),
            0.20: (0.164, 0.027, 0.983, 0.017),
            0.22: (0.247, 0.018, 0.989, 0.019),
            0.24: (0.409, 0.012, 1.0, 0.0),
        },
        "amlag": {
            0.16: (0.011, 0.003, 0.95, 0.029),
            0.18: (0.11, 0.01, 0.95, 0.033),
            0.20: (0.255, 0.023, 0.955, 0.025),
            0.22: (0.387, 0.039, 0.944, 0.02),
            0.24: (0.457, 0.008, 0.964, 0.017),
        },
        "rbsl": {
            0.16: (0.362, 0.066, 0.994, 0.01),
            0.18: (0.484, 0.016, 1.0, 0.0),
            0.20: (0.571, 0.013, 1.0, 0.0),
            0.22: (0.64, 0.053, 0.99, 0.01),
            0.24: (0.701, 0.019, 1.0, 0.0),
        },
        "wgcsl": {
            0.16: (0.462, 0.0148, 1.0, 0.0),
            0.18: (0.513, 0.048, 0.994, 0.01),
            0.20: (0.588, 0.066, 1.0, 0.0),
            0.22: (0.699, 0.019, 0.994, 0.01),
            0.24: (0.729, 0.038, 0.989, 0.01),
        },
    },
    zero_shot=(0.18, 0.20, 0.22, 0.24),
    trained_field="w_max",
    digits=2,
)

ENTRY = register(
    EnvEntry(
        spec=SPEC,
        paper_table=PAPER_TABLE,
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
