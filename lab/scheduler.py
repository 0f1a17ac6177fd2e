"""The lab's one rollout thread: every tab's newest job, batched by policy.

A tab (lab.app.Session) submits a `Job` to its `TabQueue`; the `RolloutScheduler` runs it on its own
thread and calls back on that thread into the tab: `rollout_requests(job)` for the tab's part of a
batch (lab.rollout.Request's), `publish(gen, job, results)` to draw a finished rollout and
`rollout_failed(error)` to say why one failed. A tab's part is a list of requests: its rollout first,
then what it is shown beside (lab.rollout.counterfactuals: the same start and seed under the other
prompts), so that the counterfactuals ride in the same batch and cost one forward pass a step with
the rest; `publish` gets the results in the same order. It reads the tab's `policy`, `checkpoint_path` and
`scene.spec`. Nothing here touches viser: what a tab draws is the tab's business.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from lab.log import log
from lab.scenes import Task
from radt.evaluate import RolloutStopped


@dataclass
class Job:
    """One tab's rollouts of one prompt: what the tab submits and gets back to draw."""

    task: Task
    seed: int
    n: int
    random_start: bool
    adelta: float
    t_request: float  # time.perf_counter() when the prompt changed (the drag's end)
    counterfactuals: bool = False  # also roll out the first rollout under the other prompts (same batch)
    plan: bool = False  # prompt with waypoints planned over the data (radt.plan; ours), batched apart
    z_guidance: float = 0.0  # model.z_guidance for this job's decoding (ours); jobs share a batch only at one value
    action_gain: float = 1.0  # model.action_gain (ours, continuous actions), the same


class TabQueue:
    """A tab's place in the lab's RolloutScheduler: its newest job (a newer one supersedes it, and a
    running one stops at its next step once every job of its batch is stale), its generation counter
    and the last generation published."""

    def __init__(self, scheduler: "RolloutScheduler", session):
        self.scheduler, self.session = scheduler, session
        self.generation = 0
        self.finished = 0  # generation of the last job that ran to the end and was published
        self.pending = None  # (generation, job)
        self.stopped = False

    def submit(self, job) -> int:
        with self.scheduler.cv:
            self.generation += 1
            self.pending = (self.generation, job)
            self.scheduler.cv.notify_all()
            return self.generation

    def cancel(self) -> None:
        """Make what is queued or running stale without queueing anything new (a prompt the policy
        cannot read replaces it): the running batch stops at its next step, nothing is drawn."""
        with self.scheduler.cv:
            self.generation += 1
            self.pending = None
            self.scheduler.cv.notify_all()

    def stale(self, gen: int) -> bool:
        return self.stopped or gen != self.generation

    def wait(self, gen: int, timeout: float) -> bool:
        """Until the job of generation `gen` (or a newer one) has been published."""
        end = time.monotonic() + timeout
        with self.scheduler.cv:
            while self.finished < gen:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self.scheduler.cv.wait(left)
        return True

    def stop(self) -> None:
        with self.scheduler.cv:
            self.stopped = True
            self.pending = None
            self.scheduler.cv.notify_all()


class RolloutScheduler:
    """One thread rolls out for every tab. Each round it takes each tab's newest job, groups the jobs
    by policy (checkpoint and adelta) and runs each group as one batch (lab.rollout.run_batch): one
    forward pass a step serves every tab, so many tabs dragging at once cost about what one does, where
    a thread each would fight over the CPU's cores. A batch that fails is retried job by job, so a bad
    prompt fails only its own tab. Rollouts never run on viser's event loop.

    A job that arrives while a batch of its policy runs does not always wait for it: at every step
    the batch checks `absorbs`, and when restarting it with the newcomers costs less waiting in all
    than letting them wait, it stops and the next round runs its live jobs and the newcomers as one
    batch (a superseded job of the batch is dropped then, its tab's newer job taking its place). The
    restarted jobs' rollouts are the same (same seeds, same prompts), only later."""

    MAX_RESTARTS = 3  # a job is restarted at most this often, so newcomers cannot starve it

    def __init__(self, name: str = "radt-lab rollouts"):
        self.cv = threading.Condition()
        self.queues: list[TabQueue] = []
        self._stop = False
        self.batches: list[int] = []  # jobs per batch run (the benchmark reads it)
        self.restarts = 0  # batches stopped to take in newcomers
        self._restarted: dict[TabQueue, tuple[int, int]] = {}  # queue -> (generation, times restarted)
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def queue(self, session) -> TabQueue:
        q = TabQueue(self, session)
        with self.cv:
            self.queues.append(q)
        return q

    def stop(self) -> None:
        with self.cv:
            self._stop = True
            self.cv.notify_all()
        self._thread.join(timeout=10)

    def _take(self) -> list[tuple[TabQueue, int, object]]:
        with self.cv:
            while not self._stop and not any(q.pending for q in self.queues):
                self.cv.wait()
            if self._stop:
                return []
            jobs = [(q, *q.pending) for q in self.queues if q.pending and not q.stopped]
            for q in self.queues:
                q.pending = None
            self.queues = [q for q in self.queues if not q.stopped]
            self._restarted = {q: n for q, n in self._restarted.items() if not q.stopped}
            return jobs

    def _loop(self) -> None:
        while True:
            jobs = self._take()
            if not jobs:
                if self._stop:
                    return
                continue
            groups: dict[tuple, list] = {}
            for q, gen, job in jobs:
                if q.session.policy is not None:
                    groups.setdefault(self._key(q, job), []).append((q, gen, job))
            for group in groups.values():
                self._run(group)

    @staticmethod
    def _key(q: TabQueue, job) -> tuple:
        """Jobs with the same key share a batch: the same checkpoint at the same adelta, z-guidance and
        action gain (one policy decodes the batch), planned or not (a batch's rollouts all follow one planner's
        waypoints, or none)."""
        return (
            str(q.session.checkpoint_path),
            float(job.adelta),
            float(job.z_guidance),
            float(job.action_gain),
            bool(job.plan),
        )

    def absorbs(self, group: list, step: int, steps: int) -> bool:
        """Whether the batch of `group`, about to take step `step` of at most `steps`, should stop and
        start again with the jobs of its policy that arrived since it started. Restarting costs each of
        its live jobs the `step` steps done; letting the newcomers wait costs each of them the
        `steps - step` left at most: restart when the first is smaller (and no live job has been
        restarted MAX_RESTARTS times). A superseded job counts as neither: it is dropped."""
        if step == 0 or not any(q.pending for q in self.queues):  # unlocked glance first: polled every step
            return False
        key = self._key(group[0][0], group[0][2])
        with self.cv:
            new = sum(
                1
                for q in self.queues
                if q.pending and not q.stopped and q.session.policy is not None and self._key(q, q.pending[1]) == key
            )
            live = [(q, gen) for q, gen, _ in group if not q.stale(gen)]
            if not new or any(self._times_restarted(q, gen) >= self.MAX_RESTARTS for q, gen in live):
                return False
            return len(live) * step < new * (steps - step)

    def _times_restarted(self, q: TabQueue, gen: int) -> int:
        g, n = self._restarted.get(q, (0, 0))
        return n if g == gen else 0

    def _requeue(self, group: list) -> None:
        """Put a stopped batch's live jobs back (the next round runs them with the newcomers)."""
        with self.cv:
            self.restarts += 1
            for q, gen, job in group:
                if not q.stale(gen) and q.pending is None:
                    q.pending = (gen, job)
                    self._restarted[q] = (gen, self._times_restarted(q, gen) + 1)
            self.cv.notify_all()

    def _run(self, group: list) -> None:
        try:
            self._run_batch(group)
        except RolloutStopped:  # every job of the batch has a newer one waiting, or newcomers join it
            return
        except Exception as e:  # noqa: BLE001 - a failed rollout must not stop the lab's rollouts
            if len(group) > 1:  # find the job that failed: the others still get their rollouts
                for one in group:
                    self._run([one])
                return
            q, gen, _ = group[0]
            log(f"rollout failed: {type(e).__name__}: {e}")
            if not q.stale(gen):
                try:
                    q.session.rollout_failed(e)  # the tab says why; its next prompt change runs again
                except Exception as e2:  # noqa: BLE001 - a closed tab cannot be told
                    log(f"could not show the failure: {e2}")
            self._finish(group)

    def _run_batch(self, group: list) -> None:
        from lab.rollout import run_batch

        policy = group[0][0].session.policy
        policy.adelta = group[0][2].adelta
        policy.z_guidance = group[0][2].z_guidance  # read at reset: run_batch resets the policy first
        policy.action_gain = group[0][2].action_gain  # read at every act
        parts = [list(q.session.rollout_requests(job)) for q, _, job in group]
        requests = [r for part in parts for r in part]
        self.batches.append(len(group))
        sp = group[0][0].session.scene.spec
        step = -1

        def should_stop() -> bool:  # polled before every step
            nonlocal step
            step += 1
            if self._stop or all(q.stale(gen) for q, gen, _ in group):
                return True
            if self.absorbs(group, step, sp.max_episode_steps):
                self._requeue(group)
                return True
            return False

        planner = group[0][0].session.make_planner() if group[0][2].plan else None
        results = run_batch(policy, sp, requests, should_stop=should_stop, planner=planner)
        at = 0
        for (q, gen, job), part in zip(group, parts):
            mine, at = results[at : at + len(part)], at + len(part)
            if not q.stale(gen):
                q.session.publish(gen, job, mine)
        self._finish(group)

    def _finish(self, group: list) -> None:
        with self.cv:
            for q, gen, _ in group:
                if not q.stale(gen):
                    q.finished = gen
            self.cv.notify_all()
