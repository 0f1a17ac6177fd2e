"""CardiogenesisCellReprogramming: reach a heart-field gene expression state while avoiding others
(paper section 4.3, appendix C.2).

The 15-gene Boolean network of mouse cardiogenesis (assets/cardiogenesis.bnet) is parsed, never
hand-translated. A step: the action flips one gene (inputs included), then k asynchronous updates
follow, each picking one of the 15 genes uniformly and setting it to its rule's value. The state
after those k updates is the next state, attractor or not.

Speed: the network has only 2^15 states, so the effect of updating gene g in state s is tabulated
once at import (`_UPDATE[g, s]` = the state index afterwards); a step is k table lookups.

A state index packs the bits as sum_i bit_i * 2^i, bit i being the i-th character of a state string
and `GENES[i]` its gene (the case-sensitive sort of the node names, as in the .bnet header).
"""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np

from radt import boxes as _boxes
from radt.envs import _task

BNET_PATH = Path(__file__).with_name("assets") / "cardiogenesis.bnet"

# ---------------------------------------------------------------------------------------------
# .bnet parsing: "target, rule" lines; rules use & (and), | (or), ! (not), parentheses, names and
# the constants 0/1. Precedence ! > & > |. Parsed into a small tree of tuples, evaluated with numpy.
#   ("var", name) | ("const", bool) | ("not", e) | ("and", (e, ...)) | ("or", (e, ...))
# ---------------------------------------------------------------------------------------------

_TOKEN = re.compile(r"\s*(?:([A-Za-z_][A-Za-z0-9_.]*)|([01])|([&|!()]))")


class BnetError(ValueError):
    """A .bnet text that is not a valid Boolean network."""


def _tokenize(rule: str, where: str) -> list[tuple[str, str]]:
    tokens, pos = [], 0
    rule = rule.rstrip()
    while pos < len(rule):
        m = _TOKEN.match(rule, pos)
        if m is None or m.end() == pos:
            raise BnetError(f"{where}: unexpected character {rule[pos:].strip()[:1]!r} in rule {rule!r}")
        name, const, op = m.groups()
        tokens.append(("name", name) if name else ("const", const) if const else ("op", op))
        pos = m.end()
    return tokens


def _parse_rule(rule: str, where: str):
    tokens = _tokenize(rule, where)
    pos = 0

    def peek():
        return tokens[pos] if pos < len(tokens) else ("end", "")

    def take(expected=None):
        nonlocal pos
        tok = peek()
        if expected is not None and tok != ("op", expected):
            raise BnetError(f"{where}: expected {expected!r}, got {tok[1] or 'end of rule'!r} in {rule!r}")
        pos += 1
        return tok

    def disjunction():
        terms = [conjunction()]
        while peek() == ("op", "|"):
            take()
            terms.append(conjunction())
        return terms[0] if len(terms) == 1 else ("or", tuple(terms))

    def conjunction():
        factors = [factor()]
        while peek() == ("op", "&"):
            take()
            factors.append(factor())
        return factors[0] if len(factors) == 1 else ("and", tuple(factors))

    def factor():
        kind, text = peek()
        if (kind, text) == ("op", "!"):
            take()
            return ("not", factor())
        if (kind, text) == ("op", "("):
            take()
            inner = disjunction()
            take(")")
            return inner
        if kind == "name":
            take()
            return ("var", text)
        if kind == "const":
            take()
            return ("const", text == "1")
        raise BnetError(
            f"{where}: expected a gene name, a constant, '!' or '(', got {text or 'end of rule'!r} in {rule!r}"
        )

    tree = disjunction()
    if pos != len(tokens):
        raise BnetError(f"{where}: unexpected {tokens[pos][1]!r} after a complete rule in {rule!r}")
    return tree


def _names(tree) -> set[str]:
    kind, arg = tree
    if kind == "var":
        return {arg}
    if kind == "const":
        return set()
    if kind == "not":
        return _names(arg)
    return set().union(*(_names(t) for t in arg))


def parse_bnet(text: str) -> dict:
    """{target: rule tree} in file order. Every name a rule uses must be a target itself."""
    rules = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line or line.startswith("targets,"):  # BoolNet files may open with a header line
            continue
        where = f"line {lineno}"
        if "," not in line:
            raise BnetError(f"{where}: expected 'target, rule', got {raw!r}")
        target, rule = (part.strip() for part in line.split(",", 1))
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.]*", target):
            raise BnetError(f"{where}: {target!r} is not a valid node name")
        if target in rules:
            raise BnetError(f"{where}: node {target!r} has a second rule")
        rules[target] = _parse_rule(rule, where)
    if not rules:
        raise BnetError("no rules found")
    for target, tree in rules.items():
        unknown = sorted(_names(tree) - set(rules))
        if unknown:
            raise BnetError(f"rule of {target!r} uses {unknown}, which have no rule of their own")
    return rules


def evaluate(tree, values: dict) -> np.ndarray:
    """A rule tree on boolean arrays (one per node name), broadcast elementwise."""
    kind, arg = tree
    if kind == "var":
        return values[arg]
    if kind == "const":
        return np.bool_(arg)
    if kind == "not":
        return ~evaluate(arg, values)
    parts = [evaluate(t, values) for t in arg]
    out = parts[0]
    for p in parts[1:]:
        out = (out & p) if kind == "and" else (out | p)
    return out


# ---------------------------------------------------------------------------------------------
# The network, tabulated over all 2^15 states
# ---------------------------------------------------------------------------------------------

RULES = parse_bnet(BNET_PATH.read_text())
GENES: tuple[str, ...] = tuple(sorted(RULES))  # bit order: case-sensitive sort, as in the file header
N_GENES = len(GENES)
N_STATES = 1 << N_GENES

_INDEX = np.arange(N_STATES, dtype=np.int64)
ALL_STATES = ((_INDEX[:, None] >> np.arange(N_GENES)) & 1).astype(np.int8)  # (2^15, 15) bits of each index
_ALL_STATES_F32 = ALL_STATES.astype(np.float32)
# _NEXT[g, s]: the value gene g's rule gives in state s
_NEXT = np.stack(
    [evaluate(RULES[g], {n: ALL_STATES[:, j].astype(bool) for j, n in enumerate(GENES)}) for g in GENES]
).astype(np.int64)
# _UPDATE[g, s]: the state index after setting gene g to its rule's value in state s
_UPDATE = (_INDEX & ~(1 << np.arange(N_GENES))[:, None]) | (_NEXT << np.arange(N_GENES)[:, None])


def state_to_index(state) -> int:
    return int(np.asarray(state, dtype=np.int64) @ (1 << np.arange(N_GENES)))


def state_from_string(text: str, name: str = "state string") -> np.ndarray:
    """'000010010100000' -> (15,) int8; bit i is GENES[i]."""
    if not isinstance(text, str) or len(text) != N_GENES or set(text) - {"0", "1"}:
        got = f"{len(text)} characters" if isinstance(text, str) else type(text).__name__
        raise ValueError(
            f"{name} {text!r}: expected {N_GENES} characters, each '0' or '1' "
            f"(bit i = gene i of {list(GENES)}); got {got}"
        )
    return np.frombuffer(text.encode(), dtype=np.uint8).astype(np.int8) - ord("0")


def state_to_string(state) -> str:
    return "".join("1" if b else "0" for b in np.asarray(state).reshape(-1))


def fixed_points() -> np.ndarray:
    """(n, 15) int8: the states where every rule already holds (stable attractors), in index order."""
    stable = np.all(_UPDATE == _INDEX, axis=0)
    return ALL_STATES[stable].copy()


GOALS = {
    "fhf": "000010010100000",  # the paper's stated FHF goal: GATAs, Nkx2_5, Tbx5 on
    "fhf_bmp2": "100010010101100",  # the FHF attractor with the BMP2 inputs on: what the paper's examples fit
}


def _bits(value, name: str) -> np.ndarray:
    """A state given as a name in GOALS, a bit string or a (15,) array of 0/1 -> (15,) int8."""
    if isinstance(value, str):
        if value in GOALS:
            return state_from_string(GOALS[value])
        try:
            return state_from_string(value, name)
        except ValueError as e:
            raise ValueError(f"{e}; or a named state {sorted(GOALS)}") from None
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (N_GENES,) or not np.all((arr == 0) | (arr == 1)):
        raise ValueError(f"{name}: expected {N_GENES} values each 0 or 1, got {np.asarray(value).tolist()}")
    return arr.astype(np.int8)


class CardiogenesisEnv(gym.Env):
    """Flip one gene per step and let the network settle for k asynchronous updates.

    Observation MultiBinary(15) (bit i = GENES[i]); action Discrete(15): the gene to flip.
    Success: the state equals the goal. Avoid regions are states, as boxes [s - 0.001, s + 0.001].
    Reward: 1 on success, else 0 (RADT does not use it).
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}
    OPTIONS = ("goal", "avoid_boxes", "avoid_states", "start_state")

    def __init__(self, goal="fhf_bmp2", k: int = 10, terminate_on_success: bool = True, render_mode: str | None = None):
        self.default_goal = _bits(goal, "goal")
        self.k = _task.check_count(k, "k")
        self.terminate_on_success = bool(terminate_on_success)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: allowed {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.observation_space = gym.spaces.MultiBinary(N_GENES)
        self.action_space = gym.spaces.Discrete(N_GENES)
        self._fixed_points = fixed_points()
        self._index = 0
        self._task = None

    # -- task --------------------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        opts = _task.check_options(options, self.OPTIONS, "cardio")
        _task.exclusive(opts, ("avoid_boxes", "avoid_states"), "cardio")
        goal = self.default_goal if opts.get("goal") is None else _bits(opts["goal"], "goal")

        if opts.get("avoid_boxes") is not None:
            avoid_boxes = _task.policy_boxes(opts["avoid_boxes"], N_GENES)
            avoid_states = None  # boxes posed directly have no single state behind them
        else:
            states = opts.get("avoid_states")
            avoid_states = self._avoid_states([] if states is None else states)
            avoid_boxes = _boxes.from_state(avoid_states.astype(np.float32), margin=0.001)

        if opts.get("start_state") is not None:
            start = _bits(opts["start_state"], "start_state")
        else:
            # the paper's evaluation starts from a stable attractor; not the goal itself by default
            starts = self._fixed_points[np.any(self._fixed_points != goal, axis=1)]
            start = starts[self.np_random.integers(len(starts))]

        self._task = {
            "goal": state_to_string(goal),
            "goal_state": _task.frozen(goal),
            "avoid_boxes": _task.frozen(avoid_boxes),
            "avoid_states": None if avoid_states is None else _task.frozen(avoid_states, np.int8),
        }
        self._goal_index = state_to_index(goal)
        self._index = state_to_index(start)
        obs = ALL_STATES[self._index].copy()
        info = self._info()
        del info["cost"]  # a cost belongs to a transition
        return obs, info

    def _avoid_states(self, states) -> np.ndarray:
        if isinstance(states, str):
            states = [states]
        rows = [_bits(s, f"avoid_states[{i}]") for i, s in enumerate(states)]
        return np.stack(rows) if rows else np.zeros((0, N_GENES), np.int8)

    def task(self) -> dict:
        """The current task for drawing: goal (string), goal_state, avoid_boxes, avoid_states."""
        return dict(self._task)

    # -- dynamics ----------------------------------------------------------------------------
    def step(self, action):
        a = int(action)
        if not 0 <= a < N_GENES:
            raise ValueError(f"action {action!r}: expected a gene index in [0, {N_GENES})")
        s = self._index ^ (1 << a)
        for g in self.np_random.integers(N_GENES, size=self.k).tolist():
            s = int(_UPDATE[g, s])
        self._index = s
        obs = ALL_STATES[s].copy()
        info = self._info()
        success = info["is_success"]
        return obs, float(success), success and self.terminate_on_success, False, info

    def _info(self) -> dict:
        inside = _boxes.contains(self._task["avoid_boxes"], _ALL_STATES_F32[self._index])
        return _task.step_info(inside.any(), self._index == self._goal_index, inside, self._task)

    def render(self):
        if self.render_mode == "ansi":
            return state_to_string(ALL_STATES[self._index]) + "\n"
        return None


# ---------------------------------------------------------------------------------------------
# What the dynamics allow, computed exactly (issue #25): the network's 2^15 states and known rules
# make the best possible policy's chance of reaching the goal within the horizon, never stepping on
# an avoid state, a finite-horizon value iteration. Tells a scenario with a way around its avoid state
# (the paper's Scenario 1) from one where there is none (its Scenario 3), and how close a policy comes.
# ---------------------------------------------------------------------------------------------


def _settle(values: np.ndarray, k: int) -> np.ndarray:
    """E[values(state after k asynchronous updates) | post-perturbation state], for every state: each
    update picks one of the genes uniformly, so one update averages `values` over _UPDATE's rows."""
    out = values
    for _ in range(k):
        out = out[_UPDATE].mean(axis=0)
    return out


def next_state_distribution(state, action: int, k: int = 10) -> np.ndarray:
    """(2^15,) float64: the exact distribution of the state after one env step from `state` with the
    gene flip `action` (the flip, then k asynchronous updates, each of a uniformly drawn gene), index
    order as ALL_STATES. Says how often the dynamics alone put a trajectory in a given state."""
    a = int(action)
    if not 0 <= a < N_GENES:
        raise ValueError(f"action {action!r}: expected a gene index in [0, {N_GENES})")
    k = _task.check_count(k, "k")
    p = np.zeros(N_STATES)
    p[state_to_index(_bits(state, "state")) ^ (1 << a)] = 1.0
    for _ in range(k):  # one update: the mass of each state moves to its row of _UPDATE, 1/15 per gene
        p = sum(np.bincount(_UPDATE[g], weights=p, minlength=N_STATES) for g in range(N_GENES)) / N_GENES
    return p


def reach_avoid_optimum(start, goal, avoid_states=(), horizon: int = 30, k: int = 10) -> dict:
    """The best policy's probability of reaching `goal` from `start` within `horizon` steps without
    ever being in an avoid state after a step (the start itself does not count: it cannot be avoided,
    as in the paper's Scenario 3), and the same with no avoid state. Exact, not sampled.

    Returns {"reach_avoid": p, "reach": p without avoid states, "reach_avoid_by_step" and
    "reach_by_step": the same within 1..horizon steps (so the detour's price in steps shows),
    "start_is_avoid": bool, "first_action": the gene flip of the best first step with the avoid states}."""
    horizon = _task.check_count(horizon, "horizon")
    k = _task.check_count(k, "k")
    s0 = state_to_index(_bits(start, "start"))
    g = state_to_index(_bits(goal, "goal"))
    avoid = [
        state_to_index(_bits(a, f"avoid_states[{i}]"))
        for i, a in enumerate([avoid_states] if isinstance(avoid_states, str) else avoid_states)
    ]
    flips = _INDEX[:, None] ^ (1 << np.arange(N_GENES))  # (2^15, 15): the state after flipping gene a

    def solve(blocked: list[int]) -> tuple[list[float], int]:
        value, by_step = np.zeros(N_STATES), []  # steps left 0: no more chances
        for _ in range(horizon):
            arrive = value.copy()  # the value of arriving at a state with one step fewer left
            arrive[blocked] = 0.0  # stepping on an avoid state fails the task
            arrive[g] = 1.0  # reaching the goal ends the episode successfully
            q = _settle(arrive, k)[flips]  # (2^15, 15): expected arrival value of each flip
            value = q.max(axis=1)
            by_step.append(float(value[s0]))
        return by_step, int(q[s0].argmax())

    with_avoid, a0 = solve([a for a in avoid if a != g])
    free, _ = solve([])
    return {
        "reach_avoid": with_avoid[-1],
        "reach": free[-1],
        "reach_avoid_by_step": with_avoid,
        "reach_by_step": free,
        "start_is_avoid": s0 in avoid,
        "first_action": a0,
    }


def steps_to(by_step: list[float], p: float) -> int | None:
    """The fewest steps within which the best policy reaches the goal with probability >= p."""
    return next((h + 1 for h, v in enumerate(by_step) if v >= p), None)
