"""The lab's RolloutScheduler taking newcomers into a running batch (#12.4): a job that arrives early
in a batch of its policy restarts the batch with it, and gets the rollout it gets alone; one that
arrives late waits; a superseded job is dropped at the restart. A scripted policy holds the batch at
a chosen step, so what arrives when is fixed (no timing)."""

import threading
from types import SimpleNamespace

import numpy as np
from lab_helpers import GoalSeeker
from viser_client import FakeViserClient

from lab.app import LabServer
from lab.rollout import rollout
from lab.scenes import policy_boxes
from lab.scheduler import RolloutScheduler, TabQueue
from radt.envs import EnvPool, spec


class HeldSeeker(GoalSeeker):
    """GoalSeeker that, once armed, stops at step `hold_at` of its next rollout until released.
    Class attributes: every tab's policy is a deep copy of the server's."""

    hold_at: int | None = None
    reached = threading.Event()
    release = threading.Event()

    def act(self, states, return_attention=False):
        cls = type(self)
        if cls.hold_at is not None and self.t == cls.hold_at:
            cls.hold_at = None  # once
            cls.reached.set()
            assert cls.release.wait(30), "the test never released the held rollout"
        return super().act(states, return_attention)

    @classmethod
    def arm(cls, step: int) -> None:
        cls.reached.clear()
        cls.release.clear()
        cls.hold_at = step


def two_tabs(tmp_path):
    sp = spec("maze")
    lab = LabServer("maze", port=0, recordings_root=tmp_path, policy=HeldSeeker(sp, gain=0.3))
    clients = [FakeViserClient(lab.port) for _ in range(2)]
    s1, s2 = lab.wait_for_session(2, timeout=60)
    for s in (s1, s2):
        assert s.wait(1, 60) is not None
    return lab, clients, s1, s2


def alone(s):
    """The tab's current prompt rolled out by itself (its own envs, same seed): what a batch must give."""
    sp = s.scene.spec
    t = s.prompt.task
    envs = EnvPool().get("maze", 1)
    return rollout(
        GoalSeeker(sp, gain=0.3), sp, envs, t.goal, policy_boxes(sp, t), z=1, start=t.start, seed=int(s.gui.seed.value)
    )


def published(s) -> list[int]:
    return [t["generation"] for t in s.timings]


def test_an_early_newcomer_joins_the_running_batch_and_gets_its_own_rollout(tmp_path):
    lab, clients, s1, s2 = two_tabs(tmp_path)
    try:
        s2.set_goal([1.0, -1.0])  # tab 2 prompts another goal than tab 1
        assert s2.wait(s2.worker.generation, 60) is not None
        n_batches, restarts = len(lab.scheduler.batches), lab.scheduler.restarts
        HeldSeeker.arm(5)
        g1 = s1.request_rollout()
        assert HeldSeeker.reached.wait(30)  # tab 1's batch is at step 5 of 300
        g2 = s2.request_rollout()
        HeldSeeker.release.set()
        assert s1.wait(g1, 60) is not None and s2.wait(g2, 60) is not None
        # the batch stopped and ran again with the newcomer: one batch of both, not one after the other
        assert lab.scheduler.batches[n_batches:] == [1, 2]
        assert lab.scheduler.restarts == restarts + 1
        assert published(s1)[-1] == g1 and published(s1).count(g1) == 1
        for s in (s1, s2):  # each tab's rollout is the one of its own prompt, as if it ran alone
            ref = alone(s)
            np.testing.assert_array_equal(s.result.states, ref.states)
            np.testing.assert_array_equal(s.result.lengths, ref.lengths)
        assert not np.allclose(s1.result.states, s2.result.states)
    finally:
        for c in clients:
            c.close()
        lab.stop()


def test_a_late_newcomer_waits_for_the_running_batch(tmp_path):
    lab, clients, s1, s2 = two_tabs(tmp_path)
    try:
        # a trip the straight-line seeker cannot finish (the wall between the U's arms), so it runs past 200
        s1.edit_point("start", "-1, -1")
        s1.set_goal([-1.0, 1.0])
        assert s1.wait(s1.worker.generation, 60) is not None
        n_batches, restarts = len(lab.scheduler.batches), lab.scheduler.restarts
        HeldSeeker.arm(200)  # restarting would cost tab 1 its 200 steps; tab 2 waits 100 at most
        g1 = s1.request_rollout()
        assert HeldSeeker.reached.wait(30)
        g2 = s2.request_rollout()
        HeldSeeker.release.set()
        assert s1.wait(g1, 60) is not None and s2.wait(g2, 60) is not None
        assert lab.scheduler.batches[n_batches:] == [1, 1]
        assert lab.scheduler.restarts == restarts
    finally:
        for c in clients:
            c.close()
        lab.stop()


def test_a_superseded_job_is_dropped_when_its_batch_restarts(tmp_path):
    lab, clients, s1, s2 = two_tabs(tmp_path)
    try:
        n_batches = len(lab.scheduler.batches)
        HeldSeeker.arm(5)
        with lab.scheduler.cv:  # both jobs are pending when the scheduler looks: one batch of two
            g1 = s1.request_rollout()
            g2 = s2.request_rollout()
        assert HeldSeeker.reached.wait(30)
        assert s1.set_goal([1.0, -1.0])  # tab 1 drags again while its job runs
        g1b = s1.worker.generation
        assert g1b == g1 + 1
        HeldSeeker.release.set()
        assert s1.wait(g1b, 60) is not None and s2.wait(g2, 60) is not None
        # tab 1's newer job took the place of its superseded one in the restarted batch
        assert lab.scheduler.batches[n_batches:] == [2, 2]
        assert g1 not in published(s1) and published(s1)[-1] == g1b
        np.testing.assert_allclose(s1.result.goal_state[:2], [1.0, -1.0], atol=1e-6)
        np.testing.assert_array_equal(s1.result.states, alone(s1).states)
        assert published(s2)[-1] == g2 and published(s2).count(g2) == 1
    finally:
        for c in clients:
            c.close()
        lab.stop()


def test_absorbs_weighs_the_steps_lost_against_the_steps_waited():
    sched = RolloutScheduler()
    try:
        tab = lambda: SimpleNamespace(policy=object(), checkpoint_path="m.pt")  # noqa: E731
        job = SimpleNamespace(adelta=1.0, z_guidance=0.0, action_gain=1.0, plan=False)
        running = [TabQueue(sched, tab()) for _ in range(3)]
        newcomer = TabQueue(sched, tab())
        other_policy = TabQueue(sched, SimpleNamespace(policy=object(), checkpoint_path="other.pt"))
        sched.queues = running + [newcomer, other_policy]
        group = [(q, 1, job) for q in running]
        for q in running:
            q.generation = 1
        assert not sched.absorbs(group, 10, 300)  # nobody waits
        other_policy.pending = (1, job)
        assert not sched.absorbs(group, 10, 300)  # a job of another policy cannot join this batch
        newcomer.pending = (1, job)
        # 3 live jobs lose `step` steps each; the newcomer waits 300 - step at most
        assert sched.absorbs(group, 74, 300)  # 222 < 226
        assert not sched.absorbs(group, 75, 300)  # 225 = 225
        running[0].generation = 2  # a superseded job of the batch costs nothing to drop
        assert sched.absorbs(group, 99, 300)  # 2 * 99 < 201
        assert not sched.absorbs(group, 0, 300)  # nothing done yet: the batch was just taken
        sched._restarted[running[1]] = (1, RolloutScheduler.MAX_RESTARTS)  # restarted enough: it runs on
        assert not sched.absorbs(group, 10, 300)
    finally:
        sched.queues = []
        sched.stop()
