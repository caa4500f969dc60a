"""The parameter table of ``docs/model.md``, generated from :class:`ModelParams`.

:data:`DESCRIPTIONS` gives every field of :class:`~oversight_rl.physics.params.ModelParams` a
short description with its symbol; :func:`parameter_table` renders the markdown table (field,
symbol and meaning, default) from ``dataclasses.fields(ModelParams)``; :func:`update_document`
rewrites the table between the marker lines of a document. Run

    python -m oversight_rl.physics.parameter_table

after adding a field or changing a default (``tests/test_docs.py`` fails until the document
agrees with the code).
"""

from __future__ import annotations

import sys
from dataclasses import fields
from pathlib import Path

from oversight_rl.physics.params import ModelParams

START_MARKER = "<!-- parameter-table:start -->"
END_MARKER = "<!-- parameter-table:end -->"
DOCUMENT = Path("docs") / "model.md"  # relative to the repository root

DESCRIPTIONS: dict[str, str] = {
    # time grid
    "horizon": "`T`: horizon of an episode",
    "decision_interval": "`Delta`: time between decision epochs; controls are held over it",
    "microstep": "`dt`: simulator step, a divisor of `Delta`",
    # initial state
    "x0": "`X_0`: initial project quality",
    "r0": "`R_0`: initial recommendation error",
    # control boxes
    "action_max": "`a_max`: action box `[0, a_max]`; also the clip of the AI action",
    "effort_max": "`e_max`: effort box `[0, e_max]`",
    "switch_rate_max": "`nu_max`: switching-intensity box `[0, nu_max]`, at most `nu_bar`",
    "ai_effort": "`eps`: effective effort under the AI (automatic safeguards)",
    # project dynamics
    "delta": "`delta`: mean reversion of X",
    "sigma0": "`sigma0`: base volatility in `sigma(a) = sigma0 + sigma1 a`",
    "sigma1": "`sigma1`: action slope of `sigma(a)`",
    "gamma0": "`gamma0`: base turbulence in `gamma(L) = gamma0 + gamma1 L / (1 + L)`",
    "gamma1": "`gamma1`: incident-driven part of `gamma(L)`",
    # running and terminal rewards
    "running_linear": "`f_1` in `f(x) = f_1 x + f_2 tanh(x - x_c)`",
    "running_tanh": "`f_2` in `f(x)`",
    "terminal_linear": "`g_1` in `g(x) = g_1 x + g_2 tanh(x - x_c)`",
    "terminal_tanh": "`g_2` in `g(x)`",
    "tanh_center": "`x_c`: centre of the tanh terms of `f` and `g`",
    # operating costs
    "human_fixed_cost": "`k0`: Human fixed cost rate in `c_0 = s_c k0 + ka a^2 + ke e^2`",
    "human_action_cost": "`ka`: Human action cost coefficient",
    "human_effort_cost": "`ke`: monitoring-effort cost coefficient",
    "ai_fixed_cost": "`k_AI`: AI fixed cost rate in `c_1 = k_AI + a_hat^2`",
    # penalties
    "qv_penalty": "`eta`: quadratic-variation penalty `(eta / 2) [X]_T`",
    "switch_rate_cost": "`kappa`: switching-rate cost `(kappa / 2) nu^2` per unit time",
    "switch_fee": "`chi`: fee per realised switch (times `s_K`)",
    # Hawkes process
    "baseline_state": "`mu_S`: baseline intensity of state incidents",
    "baseline_action": "`mu_A`: baseline intensity of action incidents",
    "excitation_ss": "`A0[S,S]`: excitation of state incidents by state incidents",
    "excitation_sa": "`A0[S,A]`: excitation of state incidents by action incidents",
    "excitation_as": "`A0[A,S]`: excitation of action incidents by state incidents",
    "excitation_aa": "`A0[A,A]`: excitation of action incidents by action incidents",
    "kernel_rho": "`rho`: time scale of the kernel `phi(r) = (1 + rho r)^(-beta)`",
    "kernel_beta": "`beta`: tail exponent of `phi`",
    "kernel_fit_step": "`h`: spacing of the NNLS fit grid `r = 0, h, ..., T`",
    "kernel": "the intensity's kernel: `mixture` (the fitted exponential mixture, through the "
    "filters) or `power_law` (the exact sum of `phi` over the path's past incidents)",
    "history_capacity": "most incidents per channel a path's history holds for `power_law`; "
    "more invalidates a path",
    # marks
    "state_mark_low": "lower end of the state mark `M^S ~ U[low, high]`",
    "state_mark_high": "upper end of the state mark `M^S`",
    "action_mark_low": "lower end of the action mark `M^A ~ U[low, high]`",
    "action_mark_high": "upper end of the action mark `M^A`",
    # recommendation error
    "error_reversion": "`theta0`: mean reversion of R",
    "error_vol_scale": "`theta1`: scale of the error diffusion `theta1 s(L)`",
    "error_vol_base": "`s_0` in `s(L) = s_0 + s_1 L / (L_h + L)`",
    "error_vol_gain": "`s_1` in `s(L)`",
    "error_vol_half": "`L_h`: half-saturation intensity of `s(L)`",
    # filter grid
    "n_filters": "`K`: number of public filter rates",
    "filter_rate_step": "spacing of the filter rates `beta_k = k * step`, `k = 1..K`",
    # simulator bounds
    "incident_thinning_bound": "`lambda_bar`: candidate rate per channel; `lambda > lambda_bar` "
    "invalidates a path",
    "switch_thinning_bound": "`nu_bar`: candidate rate of switches",
    "candidate_capacity": "most candidates per channel and microstep (and switch candidates); "
    "more invalidates a path",
    # sensitivity multipliers
    "excitation_scale": "`s_A`: excitation multiplier, `A = s_A A0`",
    "human_cost_scale": "`s_c`: Human fixed-cost multiplier, `k0 -> s_c k0`",
    "switch_fee_scale": "`s_K`: switch-fee multiplier, `chi -> s_K chi`",
    # checks
    "allow_explosive": "accept an explosive incident process (branching ratio `>= 1`), for "
    "studies of the thinning bound; refused otherwise",
}


def parameter_table(params: ModelParams | None = None) -> str:
    """The markdown table of every :class:`ModelParams` field, in declaration order.

    Args:
        params: whose values fill the last column (the baseline defaults if None).

    Raises:
        KeyError: if a field has no entry in :data:`DESCRIPTIONS`.
    """
    params = params if params is not None else ModelParams()
    lines = ["| field | symbol and meaning | default |", "| --- | --- | --- |"]
    for f in fields(ModelParams):
        if f.name not in DESCRIPTIONS:
            raise KeyError(f"ModelParams.{f.name} has no entry in parameter_table.DESCRIPTIONS")
        meaning = DESCRIPTIONS[f.name].replace("|", "\\|")
        lines.append(f"| `{f.name}` | {meaning} | `{getattr(params, f.name)!r}` |")
    return "\n".join(lines)


def _split(text: str, path: Path) -> tuple[str, str, str]:
    """``(before, table, after)`` of a document around its marker lines."""
    if text.count(START_MARKER) != 1 or text.count(END_MARKER) != 1:
        raise ValueError(f"{path} must hold each of {START_MARKER} and {END_MARKER} exactly once")
    before, rest = text.split(START_MARKER)
    table, after = rest.split(END_MARKER)
    return before, table.strip("\n"), after


def document_table(path: str | Path) -> str:
    """The table currently between the markers of the document at ``path``."""
    path = Path(path)
    return _split(path.read_text(encoding="utf-8"), path)[1]


def update_document(path: str | Path, params: ModelParams | None = None) -> bool:
    """Rewrite the table between the markers of ``path``; returns whether the file changed."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    before, _, after = _split(text, path)
    new = f"{before}{START_MARKER}\n{parameter_table(params)}\n{END_MARKER}{after}"
    if new == text:
        return False
    path.write_text(new, encoding="utf-8")
    return True


def default_document() -> Path:
    """``docs/model.md`` of the repository that holds this package (an editable install)."""
    return Path(__file__).resolve().parents[2] / DOCUMENT


def main() -> None:
    """Rewrite the parameter table of ``docs/model.md``."""
    path = default_document()
    if not path.is_file():
        sys.exit(
            f"{path} does not exist: run this from a clone of the repository with an editable "
            "install (pip install -e .); an installed package carries no docs/"
        )
    changed = update_document(path)
    print(f"{path}: parameter table {'updated' if changed else 'already up to date'}")


if __name__ == "__main__":
    main()
