"""Network delegation maps: what a network policy does for one agent as a function of its own
incident load, its neighbours' load and whether the supervisor is busy elsewhere.

The loads are the canonical histories of :mod:`oversight_rl.analysis.maps` (``k`` incidents of
each type spread over the last ``window``), each agent's observation that of
:func:`~oversight_rl.analysis.maps.map_states` at the model's initial quality ``x0``. Agent 0
carries the own load ``k`` in the regime of the map; every other agent the neighbours' load
``k'`` under the AI, except agent 1, which is under the Human when the supervisor is *busy
elsewhere*; the free supervisors are ``m`` minus the agents under the Human. The rule
(:meth:`NetworkMap.rule`) is the single-agent maps' rule read off agent 0: under the AI the
smallest own load at which a take-over is likely (``nu > ln 2 / switch_horizon``), under the
Human the largest at which a hand-back is, for every time, neighbours' load and busy flag.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import torch
from tensordict import TensorDict

from oversight_rl.analysis.maps import NONE, LoadStates, MapConfig, load_states, map_states
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.envs.network import GROUP
from oversight_rl.envs.policy import Policy
from oversight_rl.physics.regimes import AI, HUMAN

BUSY = (False, True)  # is the supervisor busy with another agent?


@dataclass
class NetworkMap:
    """Agent 0's controls ``[time, regime, busy, k_own, k_neighbours, 3]`` (float64; nan where
    the state cannot occur: under the Human and busy elsewhere with one supervisor)."""

    name: str
    config: MapConfig
    loads: LoadStates
    agents: int
    supervisors: int
    controls: torch.Tensor

    def rule(self) -> dict[str, torch.Tensor]:
        """``take_back`` and ``hand_back`` ``[time, busy, k_neighbours]`` (``NONE``: no load of
        the grid; under the Human and busy with one supervisor also ``NONE``)."""
        likely = self.controls[..., 2] > self.config.threshold  # nan compares False
        k = torch.arange(likely.shape[3])[None, None, :, None]
        ai, human = likely[:, AI], likely[:, HUMAN]
        big = likely.shape[3]
        take = torch.where(ai, k, big).amin(2)
        return {"take_back": torch.where(take == big, NONE, take),
                "hand_back": torch.where(human, k, NONE).amax(2)}

    def rule_rows(self) -> list[dict]:
        """One row per time, busy flag and neighbours' load."""
        rule, rows = self.rule(), []
        for (i, time), (b, busy), k in itertools.product(
                enumerate(self.config.times), enumerate(BUSY), range(len(self.loads.ages))):
            rows.append({"policy": self.name, "agents": self.agents,
                         "supervisors": self.supervisors, "t": time, "busy_elsewhere": busy,
                         "neighbour_load": k, "take_back_at": int(rule["take_back"][i, b, k]),
                         "hand_back_at": int(rule["hand_back"][i, b, k])})
        return rows


def network_states(spec: EnvSpec, config: MapConfig, loads: LoadStates, time: float,
                   regime: int, busy: bool) -> TensorDict | None:
    """The network observations of every ``(k_own, k_neighbours)`` (own-major), agent 0 in
    ``regime``; or None when the state cannot occur."""
    net = spec.network
    if net.agents < 2:
        raise ValueError("network maps need a network: env.agents >= 2 (an agent and its "
                         "neighbours)")
    humans = int(regime == HUMAN) + int(busy)
    if humans > net.supervisors:
        return None
    single = dataclasses.replace(config, qualities=[spec.params.x0])
    own = map_states(spec, single, loads, time, regime)  # [K]
    neighbour = map_states(spec, single, loads, time, AI)
    busy_one = map_states(spec, single, loads, time, HUMAN) if busy else neighbour
    n = len(loads.ages)
    rows_own = own[torch.arange(n).repeat_interleave(n)]
    rows_nbr = torch.arange(n).repeat(n)
    agents = [rows_own, busy_one[rows_nbr]] + [neighbour[rows_nbr]] * (net.agents - 2)
    group = torch.stack(agents, dim=1)
    free = torch.full((n * n, 1), float(net.supervisors - humans), dtype=spec.dtype)
    return TensorDict({GROUP: group, "free_supervisors": free}, batch_size=[n * n])


def network_map(policy: Policy, spec: EnvSpec, config: MapConfig,
                name: str | None = None) -> NetworkMap:
    """Agent 0's controls under ``policy`` on every state of the network map."""
    loads = load_states(spec, config)
    n = len(loads.ages)
    out = torch.full((len(config.times), 2, len(BUSY), n, n, 3), float("nan"),
                     dtype=torch.float64)
    with torch.no_grad():
        for (i, time), regime, (b, busy) in itertools.product(
                enumerate(config.times), (HUMAN, AI), enumerate(BUSY)):
            td = network_states(spec, config, loads, time, regime, busy)
            if td is None:
                continue
            action = policy(td).get((GROUP, "action"))[:, 0].double()
            out[i, regime, b] = action.view(n, n, 3)
    return NetworkMap(name or policy.label, config, loads, spec.network.agents,
                      spec.network.supervisors, out)
