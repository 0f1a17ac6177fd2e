"""Eight tabs dragging at once on 127.0.0.1 (bounded in count and time): no errors, every tab's
rollout is of its own prompt, and the scheduler serves them in shared batches (#12.4)."""

import threading
import time

import numpy as np
from lab_helpers import checkpoints, wait_until  # noqa: F401 - fixture
from viser_client import FakeViserClient

from lab.app import LabServer

N_TABS = 8
DRAGS = 6  # per tab
GOALS = [(-1.0 + 0.25 * i, 1.0 - 0.1 * j, 0.1) for i in range(N_TABS) for j in range(2)]


def test_eight_tabs_drag_at_once_and_each_gets_its_own_rollouts(checkpoints, tmp_path):
    lab = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=tmp_path)
    try:
        clients = [FakeViserClient(lab.port) for _ in range(N_TABS)]
        sessions = lab.wait_for_session(N_TABS, timeout=60)
        for s in sessions:
            assert s.wait(1, 120) is not None
        errors = []

        def drag(k: int):
            s, c = sessions[k], clients[k]
            try:
                for d in range(DRAGS):
                    goal = GOALS[2 * k + d % 2]
                    c.send("TransformControlsDragStartMessage", name="/task/goal", owner=str(s.client.client_id))
                    c.send(
                        "TransformControlsUpdateMessage",
                        name="/task/goal",
                        wxyz=(1.0, 0, 0, 0),
                        position=goal,
                        owner=str(s.client.client_id),
                    )
                    c.send("TransformControlsDragEndMessage", name="/task/goal", owner=str(s.client.client_id))
                    time.sleep(0.05)
            except Exception as e:  # noqa: BLE001
                errors.append(e)

        threads = [threading.Thread(target=drag, args=(k,)) for k in range(N_TABS)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=60)
        assert not errors
        deadline = time.monotonic() + 120
        for k, s in enumerate(sessions):
            last = GOALS[2 * k + (DRAGS - 1) % 2]
            wait_until(lambda: np.allclose(s.prompt.task.goal[:2], last[:2]), what=f"tab {k}'s last goal")
            gen = s.worker.generation
            assert s.wait(gen, max(1.0, deadline - time.monotonic())) is not None, f"tab {k}: no final rollout"
            np.testing.assert_allclose(s.result.goal_state[:2], last[:2], atol=1e-5)  # its own prompt
            assert not any("failed" in m for m in s.messages), s.messages
        assert max(lab.scheduler.batches) > 1  # tabs shared forward passes
        for c in clients:
            c.close()
    finally:
        lab.stop()
