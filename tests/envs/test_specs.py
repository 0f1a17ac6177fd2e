"""The env spec table: what the rest of radt reads about each environment instead of its name."""

import pytest

from radt.config import RelabelConfig
from radt.data.samplers import SamplerError, make_sampler
from radt.envs import SPECS, spec


def test_each_envs_knowledge_is_its_spec_entry():
    assert spec("fetch").fixed_start and not spec("maze").fixed_start and not spec("cardio").fixed_start
    assert spec("maze").start_radius == 0.5 and spec("fetch").start_radius == 0.0  # 0: success_distance
    assert {n: s.limited_region for n, s in SPECS.items()} == {
        "fetch": "",
        "maze": "free_cells",
        "cardio": "frequent_states",
    }


def test_the_limited_sampler_follows_the_spec_not_the_name():
    cfg = RelabelConfig(sampler="limited")
    assert type(make_sampler("limited", spec("maze"), None, cfg)).__name__ == "MazeFreeCellSampler"
    with pytest.raises(SamplerError, match="no limited region is defined for 'fetch'"):
        make_sampler("limited", spec("fetch"), None, cfg)
    with pytest.raises(SamplerError, match="needs the dataset"):
        make_sampler("limited", spec("cardio"), None, cfg)
