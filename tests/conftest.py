import pytest


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny models gain nothing from intra-op threads, and on a loaded shared machine OpenMP's
    waiting for a descheduled second thread makes each op tens of milliseconds slower."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def tiny_maze(tmp_path_factory):
    """A 900-step random-policy maze dataset (3 episodes), made once per test session."""
    from radt.data.collect import collect

    return collect("maze", steps=900, out=tmp_path_factory.mktemp("data") / "maze", workers=1, progress=False)


@pytest.fixture(scope="session")
def tiny_fetch(tmp_path_factory):
    from radt.data.collect import collect

    return collect("fetch", steps=500, out=tmp_path_factory.mktemp("data") / "fetch", workers=1, progress=False)
