"""One decision interval as a compiled per-path loop (numba, CPU, float32).

:class:`CompiledInterval` does what :meth:`Simulator._interval_eager
<oversight_rl.physics.simulator.Simulator>` does, one path at a time (a path of a network with
its ``N`` agents: their excitations at each microstep's start, each agent's microstep in agent
order, then the capacity rule on the path's switch candidates), the paths spread over the
kernel's threads (``prange``; :func:`set_threads`, by default as many as torch): the
counter-based draws of each microstep and of each incident candidate (the same hashes of
:mod:`oversight_rl.physics.noise`, so the same uniforms bit for bit; a draw that cannot change
the outcome, such as the time and mark of a rejected candidate, is not computed), the frozen
coefficients (with ``kernel="power_law"`` the exact sum over the path's stored incidents), the
exact OU steps, thinning, the filter jumps, the relaxed switches, the counts, the jump quadratic
variation, the incident report, the eight reward components and the intensity at the interval
end. Only the bookkeeping of the new state is left to torch, in the code that serves both.

The two agree to rounding, with the same discrete events on fixed seeds (tested): equivalent
operations in float32 (the same order where it matters; e.g. the AI cost is summed over the AI
microsteps rather than multiplied by ``1 - human``), but the compiled ``exp``, ``log``,
``sin``, ``cos``, ``sqrt``, ``pow`` and fused multiply-adds may round differently from torch's
vectorised kernels.
A difference in the last bit can flip a thinning or switching decision only when a uniform
falls within rounding of its threshold.

numba is an optional dependency (``pip install -e '.[fast]'``); :func:`available` says whether
it is installed. It is imported only when the first compiled interval is built (importing it
takes about 0.3 s, which eager runs do not pay); the kernel is compiled on first use and cached
on disk by numba (``cache=True``).
Unless ``NUMBA_THREADING_LAYER`` says otherwise, numba's ``workqueue`` threading layer is used:
with the OpenMP layer, the workers spin after each parallel region and slow the torch operations
that follow on a busy machine (measured on 2 cores: the running reward of 1,024 paths, 0.1 ms
per interval, took 6 ms).
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import math
import os

import numpy as np
import torch

from oversight_rl.common.checks import check_range
from oversight_rl.physics.params import REWARD_COMPONENTS
from oversight_rl.physics.regimes import HUMAN

numba = None  # the module, imported by _kernel() on first use

CONSTANTS = (  # shared by the agents; the per-agent ones are arrays (CompiledInterval)
    "ai_keep_effort", "x_drift_gain", "x_decay", "r_decay", "x_noise", "r_noise", "sigma0",
    "sigma1", "gamma0", "gamma1", "error_vol_base", "error_vol_gain", "error_vol_half",
    "action_max", "x_low", "x_high", "inv_dx", "top_cell", "dt", "incident_bound",
    "switch_bound", "mark_low_s", "mark_low_a", "mark_width_s", "mark_width_a", "jump_rate_s",
    "jump_rate_a", "two_pi", "uniform_scale", "one", "zero", "half", "minus_two",
    "running_linear", "running_tanh", "tanh_center", "ai_fixed_cost", "terminal_linear",
    "terminal_tanh", "human_action_cost", "human_effort_cost", "switch_rate_cost_half",
    "interval_length", "qv_half", "kernel_rho", "minus_kernel_beta",
)
_M1, _M2, _MASK = 0x85EBCA6B, 0xC2B2AE35, 0xFFFFFFFF


def available() -> bool:
    """Whether numba is installed (the compiled interval needs it)."""
    return importlib.util.find_spec("numba") is not None


def numba_version() -> str | None:
    """numba's version, or None when it is not installed (without importing it)."""
    return importlib.metadata.version("numba") if available() else None


def _uniform(table_entry, key, scale, half):  # pragma: no cover (compiled)
    """``hash_to_uniform(fmix32(table_entry ^ key))`` on uint32 bit patterns held in int64."""
    h = (table_entry ^ key) & _MASK
    h ^= h >> 16
    h = (h * _M1) & _MASK
    h ^= h >> 13
    h = (h * _M2) & _MASK
    h ^= h >> 16
    return (np.float32((h >> 8) & 0xFFFFFF) + half) * scale


def _poisson_count(cdf, u):  # pragma: no cover (compiled)
    """``torch.searchsorted(cdf, u)``: the number of CDF entries below ``u``."""
    count = 0
    while count < cdf.shape[0] and cdf[count] < u:
        count += 1
    return count


def _power_sum(times, stored, now, rho, minus_beta, one):  # pragma: no cover (compiled)
    """The power law's ``H`` at ``now`` of the first ``stored`` incident ``times``."""
    h = one - one
    for slot in range(min(stored, times.shape[0])):
        h += (one + rho * (now - times[slot])) ** minus_beta
    return h


def _excitation(exact, times, stored, now, rho, minus_beta, one, zp, weights):  # pragma: no cover
    """``(H_S, H_A)`` at ``now``: the power law over the stored incident ``times`` ``[2, C]``
    when ``exact``, else the mixture's filters ``zp`` ``[2, K]`` weighted."""
    h_s = one - one
    h_a = one - one
    if exact:
        h_s = _power_sum(times[0], int(stored[0]), now, rho, minus_beta, one)
        h_a = _power_sum(times[1], int(stored[1]), now, rho, minus_beta, one)
    else:
        for k in range(weights.shape[0]):
            h_s += zp[0, k] * weights[k]
            h_a += zp[1, k] * weights[k]
    return h_s, h_a


def _coupled(h, base, i, agents, coupling, adjacency):  # pragma: no cover (compiled)
    """Agent ``i``'s excitation with the cross term, ``H^i + c sum_j G_ij H^j`` (``h``: the
    excitations ``[rows, 2]`` of the path's agents from row ``base``)."""
    h_s = h[base + i, 0]
    h_a = h[base + i, 1]
    if coupling != 0.0:
        cross_s = coupling * 0.0
        cross_a = coupling * 0.0
        for j in range(agents):
            cross_s += h[base + j, 0] * adjacency[i, j]
            cross_a += h[base + j, 1] * adjacency[i, j]
        h_s += coupling * cross_s
        h_a += coupling * cross_a
    return h_s, h_a


def _interval(c, J, horizon, weights, decay, rates, cells, agents, supervisors, coupling,
              adjacency, baseline, excitation, human_cost, fee, x, r, rec, human, z, counts,
              history, microstep, keys, a, e, nu, step_table, candidate_table, candidate_cdf,
              switch_cdf, pairs, tails, components, human_time, diffusion_qv, jump_qv, switches,
              intensity, ages, mask, invalid, refused, work, h, flip):  # pragma: no cover
    (ai_keep_effort, x_drift_gain, x_decay, r_decay, x_noise, r_noise, sigma0, sigma1, gamma0,
     gamma1, error_vol_base, error_vol_gain, error_vol_half, action_max, x_low, x_high, inv_dx,
     top_cell, dt, incident_bound, switch_bound, mark_low_s, mark_low_a, mark_width_s,
     mark_width_a, jump_rate_s, jump_rate_a, two_pi, uniform_scale, one, zero, half, minus_two,
     running_linear, running_tanh, tanh_center, ai_fixed_cost, terminal_linear, terminal_tanh,
     human_action_cost, human_effort_cost, switch_rate_cost_half, interval_length, qv_half,
     kernel_rho, minus_kernel_beta) = c
    K = weights.shape[0]
    exact = history.shape[2] > 0  # the power law over the stored incidents, not the filters
    history_capacity = history.shape[2]
    capacity = candidate_cdf.shape[0] - 1
    report = ages.shape[2]
    binds = supervisors < agents
    # work columns: 0 the largest intensity, 1 the jump QV, 2 the running reward, 3 the Human
    # microsteps, 4 the AI cost, 5 the variance, 6 / 7 the interval's reported incidents
    for path in numba.prange(x.shape[0] // agents):
        base = path * agents
        for row in range(base, base + agents):
            work[row, 0] = -np.inf
            for k in range(1, 8):
                work[row, k] = zero
            invalid[row] = False
            switches[row] = zero
            refused[row] = zero
        for j in range(J):
            for row in range(base, base + agents):  # every agent's excitation at the start
                h[row, 0], h[row, 1] = _excitation(
                    exact, history[row], counts[row], np.float32(microstep[row] + j) * dt,
                    kernel_rho, minus_kernel_beta, one, z[row], weights)
            for i in range(agents):
                row = base + i
                m = microstep[row] + j
                key = keys[row]
                xp, rp, recp, hp = x[row], r[row], rec[row], human[row]
                u_x = _uniform(step_table[m, 0], key, uniform_scale, half)
                u_r = _uniform(step_table[m, 1], key, uniform_scale, half)
                u_count_s = _uniform(step_table[m, 2], key, uniform_scale, half)
                u_count_a = _uniform(step_table[m, 3], key, uniform_scale, half)
                u_switch = _uniform(step_table[m, 4], key, uniform_scale, half)
                radius = np.sqrt(minus_two * np.log(u_x))
                angle = two_pi * u_r
                w_x = radius * np.cos(angle) * x_noise
                w_r = radius * np.sin(angle) * r_noise

                a_hat = min(max(recp, zero), action_max)
                if hp:
                    alpha_drift, sigma_base, keep = a[row] * x_drift_gain, a[row], one - e[row]
                else:
                    alpha_drift, sigma_base, keep = a_hat * x_drift_gain, a_hat, ai_keep_effort
                sigma = sigma_base * sigma1 + sigma0
                h_s, h_a = _coupled(h, base, i, agents, coupling, adjacency)
                lam_s = baseline[i, 0] + keep * (h_s * excitation[i, 0] + h_a * excitation[i, 1])
                lam_a = baseline[i, 1] + keep * (h_s * excitation[i, 2] + h_a * excitation[i, 3])
                work[row, 0] = max(work[row, 0], lam_s, lam_a)
                big_l = lam_s + lam_a
                gamma = (big_l / (big_l + one)) * gamma1 + gamma0
                error_vol = (big_l / (big_l + error_vol_half)) * error_vol_gain + error_vol_base
                variance = sigma * sigma + gamma * gamma
                work[row, 2] += running_linear * xp + running_tanh * np.tanh(xp - tanh_center)
                if hp:
                    work[row, 3] += one
                else:
                    work[row, 4] += ai_fixed_cost + a_hat * a_hat
                work[row, 5] += variance
                y_x = alpha_drift + np.sqrt(variance) * w_x + xp * x_decay
                y_r = rp * r_decay + error_vol * w_r
                for k in range(K):
                    z[row, 0, k] *= decay[k]
                    z[row, 1, k] *= decay[k]

                for channel in range(2):
                    u_count = u_count_s if channel == 0 else u_count_a
                    if u_count <= candidate_cdf[0]:
                        continue
                    drawn = _poisson_count(candidate_cdf, u_count)
                    if drawn > capacity:
                        invalid[row] = True
                        drawn = capacity
                    lam = lam_s if channel == 0 else lam_a
                    for slot in range(drawn):
                        cell = (m * 2 + channel) * capacity + slot
                        u_thin = _uniform(candidate_table[cell, 1], key, uniform_scale, half)
                        if not u_thin * incident_bound < lam:
                            continue  # rejected: its time and mark are never needed
                        u_time = _uniform(candidate_table[cell, 0], key, uniform_scale, half)
                        u_mark = _uniform(candidate_table[cell, 2], key, uniform_scale, half)
                        age = (one - u_time) * dt
                        if channel == 0:
                            mark = mark_low_s + mark_width_s * u_mark
                            y_x += -mark * np.exp(-jump_rate_s * age)
                            work[row, 1] += mark * mark
                        else:
                            mark = mark_low_a + mark_width_a * u_mark
                            y_r += -mark * np.exp(-jump_rate_a * age)
                        rank = int(work[row, 6 + channel])
                        work[row, 6 + channel] += one
                        for k in range(K):
                            z[row, channel, k] += np.exp(-age * rates[k])
                        stored = int(counts[row, channel])
                        if stored < history_capacity:
                            history[row, channel, stored] = np.float32(m + 1) * dt - age
                        elif exact:
                            invalid[row] = True
                        counts[row, channel] += one
                        if rank < report:
                            ages[row, channel, rank] = age + np.float32(J - 1 - j) * dt
                            mask[row, channel, rank] = True
                        else:
                            invalid[row] = True

                flip[row] = False
                if u_switch > switch_cdf[0]:
                    drawn = _poisson_count(switch_cdf, u_switch)
                    if drawn > capacity:
                        invalid[row] = True
                    u_accept = _uniform(step_table[m, 5], key, uniform_scale, half)
                    flip[row] = u_accept > (one - nu[row] / switch_bound) ** np.float32(drawn)
                x[row], r[row] = y_x, y_r
                s = (y_x - x_low) * inv_dx
                cell = min(max(np.floor(s), zero), top_cell)
                at = int(cell) + (m + 1) * cells
                if y_x >= x_low and y_x <= x_high:
                    rec[row] = pairs[at, 0] + (s - cell) * pairs[at, 1] + y_r
                else:
                    rec[row] = tails[m + 1] + y_r
            if binds:  # the capacity rule: hand-backs first, then take-overs in agent order
                free = supervisors
                for row in range(base, base + agents):
                    if human[row] and not flip[row]:
                        free -= 1
                for row in range(base, base + agents):
                    if flip[row] and not human[row]:
                        if free > 0:
                            free -= 1
                        else:
                            flip[row] = False
                            refused[row] += one
            for row in range(base, base + agents):
                if flip[row]:
                    human[row] = not human[row]
                    switches[row] += one
        for row in range(base, base + agents):  # the excitations at the interval's end
            h[row, 0], h[row, 1] = _excitation(
                exact, history[row], counts[row], np.float32(microstep[row] + J) * dt,
                kernel_rho, minus_kernel_beta, one, z[row], weights)
        for i in range(agents):
            row = base + i
            xp = x[row]
            human_dt = work[row, 3] * dt
            variance_dt = work[row, 5] * dt
            ap, ep, nup = a[row], e[row], nu[row]
            terminal = zero
            if microstep[row] + J >= horizon:
                terminal = terminal_linear * xp + terminal_tanh * np.tanh(xp - tanh_center)
            components[row, 0] = work[row, 2] * dt
            components[row, 1] = terminal
            components[row, 2] = -(human_cost[i] + human_action_cost * ap * ap
                                   + human_effort_cost * ep * ep) * human_dt
            components[row, 3] = -(work[row, 4] * dt)
            components[row, 4] = -switch_rate_cost_half * nup * nup * interval_length
            components[row, 5] = -fee[i] * switches[row]
            components[row, 6] = -qv_half * variance_dt
            components[row, 7] = -qv_half * work[row, 1]
            h_s, h_a = _coupled(h, base, i, agents, coupling, adjacency)
            keep = one - ep if human[row] else ai_keep_effort
            intensity[row, 0] = baseline[i, 0] + keep * (h_s * excitation[i, 0]
                                                         + h_a * excitation[i, 1])
            intensity[row, 1] = baseline[i, 1] + keep * (h_s * excitation[i, 2]
                                                         + h_a * excitation[i, 3])
            human_time[row] = human_dt
            diffusion_qv[row] = variance_dt
            jump_qv[row] = work[row, 1]
            invalid[row] = invalid[row] or work[row, 0] > incident_bound


_KERNEL = []
_THREADS = [None]  # the kernel's threads; None: torch's intra-op threads


def set_threads(threads: int | None) -> None:
    """The threads of the compiled interval, process-wide (None: ``torch.get_num_threads()``,
    the default). Its numbers do not depend on them: each path is walked by one thread."""
    if threads is not None:
        check_range("kernel_threads", threads, 1, integer=True)
    _THREADS[0] = threads


def loaded() -> bool:
    """Whether a compiled interval was built in this process (numba imported, kernel loaded)."""
    return bool(_KERNEL)


def threads_if_loaded() -> int | None:
    """:func:`threads` once a compiled interval was built in this process, else None (what a
    run records: no kernel ran)."""
    return threads() if loaded() else None


def threads() -> int:
    """The threads the compiled interval uses now: ``kernel_threads``, or torch's threads capped
    at numba's ``NUMBA_NUM_THREADS`` (known once numba is loaded).

    Raises:
        ValueError: if ``kernel_threads`` asks for more than ``NUMBA_NUM_THREADS``.
    """
    wanted = _THREADS[0]
    if numba is None:
        return wanted if wanted is not None else torch.get_num_threads()
    cap = numba.config.NUMBA_NUM_THREADS
    if wanted is not None and wanted > cap:
        raise ValueError(f"kernel_threads={wanted} is out of range; allowed: integers in "
                         f"[1, {cap}] (numba's NUMBA_NUM_THREADS)")
    return wanted if wanted is not None else min(torch.get_num_threads(), cap)


def _kernel():
    """The interval kernel, compiled (or loaded from numba's cache) on first use: numba is
    imported here, and the helpers the kernel calls are compiled to be inlined into it."""
    global numba, _uniform, _poisson_count, _power_sum, _excitation, _coupled
    if not _KERNEL:
        if not available():
            raise ImportError(
                "microstep='compiled' needs numba: pip install -e '.[fast]' "
                "(or use microstep='eager')"
            )
        import numba as numba_module

        numba = numba_module
        if "NUMBA_THREADING_LAYER" not in os.environ:
            numba.config.THREADING_LAYER = "workqueue"
        _uniform = numba.njit(inline="always")(getattr(_uniform, "py_func", _uniform))
        _poisson_count = numba.njit(inline="always")(getattr(_poisson_count, "py_func",
                                                             _poisson_count))
        _power_sum = numba.njit(inline="always")(getattr(_power_sum, "py_func", _power_sum))
        _excitation = numba.njit(inline="always")(getattr(_excitation, "py_func", _excitation))
        _coupled = numba.njit(inline="always")(getattr(_coupled, "py_func", _coupled))
        _KERNEL.append(numba.njit(parallel=True, cache=True, fastmath=False)(_interval))
    return _KERNEL[0]


def _array(value):
    """A numpy view of a CPU tensor (inputs made contiguous; outputs are allocated so)."""
    if isinstance(value, torch.Tensor):
        return value.contiguous().numpy()
    return value


class CompiledInterval:
    """The compiled twin of ``Simulator._interval_eager`` for one simulator (float32, CPU).

    It uses :func:`threads` threads (by default as many as torch).
    """

    def __init__(self, sim) -> None:
        if sim.dtype != torch.float32 or sim.device.type != "cpu":
            raise ValueError(
                f"microstep='compiled' runs in float32 on the CPU, not in {sim.dtype} on "
                f"{sim.device}; use microstep='eager' there"
            )
        _kernel()  # fail now, not at the first step, when numba is missing
        threads()  # and when kernel_threads asks for more threads than numba has
        self.sim = sim
        p, lookup = sim.params, sim.lookup
        values = {
            "ai_keep_effort": 1.0 - p.ai_effort, "x_drift_gain": sim.x_drift_gain,
            "x_decay": sim.x_decay, "r_decay": sim.r_decay, "x_noise": sim.x_noise_scale,
            "r_noise": sim.r_noise_scale * p.error_vol_scale, "sigma0": p.sigma0,
            "sigma1": p.sigma1, "gamma0": p.gamma0, "gamma1": p.gamma1,
            "error_vol_base": p.error_vol_base, "error_vol_gain": p.error_vol_gain,
            "error_vol_half": p.error_vol_half, "action_max": p.action_max,
            "x_low": lookup.x_low, "x_high": lookup.x_high, "inv_dx": lookup.inv_dx,
            "top_cell": lookup.cells - 1, "dt": p.microstep,
            "incident_bound": p.incident_thinning_bound,
            "switch_bound": p.switch_thinning_bound,
            "mark_low_s": p.state_mark_low, "mark_low_a": p.action_mark_low,
            "mark_width_s": p.state_mark_high - p.state_mark_low,
            "mark_width_a": p.action_mark_high - p.action_mark_low,
            "jump_rate_s": p.delta, "jump_rate_a": p.error_reversion,
            "two_pi": 2.0 * math.pi, "uniform_scale": 2.0**-24, "one": 1.0, "zero": 0.0,
            "half": 0.5, "minus_two": -2.0, "running_linear": p.running_linear,
            "running_tanh": p.running_tanh, "tanh_center": p.tanh_center,
            "ai_fixed_cost": p.ai_fixed_cost, "terminal_linear": p.terminal_linear,
            "terminal_tanh": p.terminal_tanh, "human_action_cost": p.human_action_cost,
            "human_effort_cost": p.human_effort_cost,
            "switch_rate_cost_half": 0.5 * p.switch_rate_cost,
            "interval_length": sim.steps_per_decision * p.microstep,
            "qv_half": 0.5 * p.qv_penalty,
            "kernel_rho": p.kernel_rho, "minus_kernel_beta": -p.kernel_beta,
        }
        self.constants = tuple(np.float32(values[name]) for name in CONSTANTS)
        agents, net = sim.agent_params, sim.network
        self.tables = tuple(_array(t) for t in (
            sim.kernel_weights[:, 0], sim.filter_decay[:, 0], sim.active_rates, lookup.cells,
        )) + (len(agents), net.supervisors, np.float32(sim.coupling),
              np.asarray(net.adjacency, dtype=np.float32),
              np.array([q.baseline for q in agents], dtype=np.float32),  # [N, 2]
              np.array([np.ravel(q.excitation_matrix) for q in agents], dtype=np.float32),
              np.array([q.human_fixed_cost_scaled for q in agents], dtype=np.float32),
              np.array([q.switch_fee_scaled for q in agents], dtype=np.float32))
        self.draws = tuple(_array(t) for t in (
            sim.noise.microstep_bits, sim.noise.candidate_bits, sim.candidate_cdf,
            sim.switch_cdf, lookup.pairs, lookup.tail,
        ))

    def __call__(self, state, a: torch.Tensor, e: torch.Tensor, nu: torch.Tensor):
        from oversight_rl.physics.intervals import IntervalSteps

        sim = self.sim
        J, n, dtype = sim.steps_per_decision, a.shape[0], sim.dtype
        x, r, rec = state.x.clone(), state.r.clone(), state.recommendation.clone()
        human = state.regime == HUMAN
        z = state.z.contiguous().clone()
        counts = state.counts.clone()
        history = state.history.contiguous().clone()
        human_time, diffusion_qv, jump_qv, switches = (
            torch.empty(n, dtype=dtype) for _ in range(4)
        )
        components = torch.empty(n, len(REWARD_COMPONENTS), dtype=dtype)
        intensity = torch.empty(n, 2, dtype=dtype)
        size = sim.max_reported_incidents
        ages = torch.zeros(n, 2, size, dtype=dtype)
        mask = torch.zeros(n, 2, size, dtype=torch.bool)
        invalid = torch.empty(n, dtype=torch.bool)
        refused = torch.empty(n, dtype=dtype)
        scratch = (np.empty((n, 8), np.float32), np.empty((n, 2), np.float32),
                   np.empty(n, np.bool_))
        numba.set_num_threads(threads())
        _kernel()(self.constants, J, sim.steps_per_episode, *self.tables, *(_array(v) for v in (
            x, r, rec, human, z, counts, history, state.microstep, sim.noise.key_bits(state.key),
            a, e, nu,
        )), *self.draws, *(_array(v) for v in (
            components, human_time, diffusion_qv, jump_qv, switches, intensity, ages, mask,
            invalid, refused,
        )), *scratch)
        return IntervalSteps(
            x=x, r=r, z=z, recommendation=rec, human=human.to(dtype),
            reward_components=components, human_time=human_time, diffusion_qv=diffusion_qv,
            counts=counts, jump_qv=jump_qv, switches=switches, intensity=intensity,
            incident_ages=ages, incident_mask=mask, invalid=invalid, history=history,
            refused=refused if sim.capacity_binds else None,
        )
