"""The figures say what they show: units, shared scales, exploration, P legend, early stops."""

import numpy as np
import pytest

import solcasadi.plots as plots
from solcasadi.exceptions import ParameterError
from solcasadi.runs import compare_lqr, run_learning


@pytest.fixture
def captured(monkeypatch):
    figs = []

    def keep(fig, path):
        figs.append(fig)
        return path

    monkeypatch.setattr(plots, "_save", keep)
    return figs


@pytest.fixture(scope="module")
def pendulum_runs():
    return compare_lqr("pendulum", [3.27, 1.92], duration=4.0)


def test_comparison_panels_share_y_scales_and_name_states_with_units(captured, pendulum_runs):
    _, trajs = pendulum_runs
    plots.plot_comparison({"LQR": trajs["lqr"], "SOL (learned)": trajs["sol"]}, "unused.png",
                          costs={"LQR": 1.0, "SOL (learned)": 2.0})
    (fig,) = captured
    ax = np.array(fig.axes).reshape(2, 2)
    for row in range(2):
        assert ax[row, 0].get_ylim() == ax[row, 1].get_ylim()
    assert [t.get_text() for t in ax[0, 0].get_legend().get_texts()] == [r"$\theta$ [rad]", r"$-\dot\theta$ [rad/s]"]
    assert ax[1, 0].get_ylabel() == "torque [N·m]"


def test_learning_figures_shade_exploration_and_name_the_largest_p_components(captured, pendulum_runs):
    _, trajs = pendulum_runs
    online = trajs["sol_online"]
    assert online.exploring is not None and online.exploring[0] and not online.exploring[-1]
    plots.plot_learning(online, "unused.png", "online trial")
    (fig,) = captured
    a, b, _ = fig.axes
    spans = [p for p in a.patches]          # axvspan patches
    assert spans, "the exploration window must be shaded"
    t_end = online.t[np.flatnonzero(online.exploring)[-1] + 1]
    assert t_end == pytest.approx(1.0, abs=0.011)       # the pendulum explores for 1 s
    labels = [t.get_text() for t in b.get_legend().get_texts()]
    assert labels[0] == f"{15 - plots.P_LABELLED} other components"
    assert "P[x1, x1]" in labels and len(labels) == plots.P_LABELLED + 1


def test_a_run_that_left_the_domain_says_so_and_its_cost_is_not_comparable(captured):
    # the pendulum in a domain too small for its exploration: the learning run stops on D
    from dataclasses import replace

    from solcasadi.systems import get_system
    narrow = replace(get_system("pendulum"), domain_low=np.array([-0.5, -0.5]), domain_high=np.array([0.5, 0.5]),
                     initial_low=np.array([-0.4, -0.4]), initial_high=np.array([0.4, 0.4]))
    _, _, traj = run_learning(narrow, x0=[0.45, 0.0], episodes=1, duration=3.0)
    assert traj.stop == "domain"
    plots.plot_comparison({"SOL": traj}, "unused.png", costs={"SOL": traj.cost})
    (fig,) = captured
    title = fig.axes[0].get_title()
    assert "left the domain" in title and "n/c" in title


def _prior_report(first, regulated, episodes):
    runs = [{"episodes_used": episodes}] * 4
    return {"seeds": 4, "runs": runs, "first_episode_regulated": first, "regulated": regulated,
            "no_prior_regulated": 1, "lqr_prior_regulated": 2, "lqr_regulated": 4, "prior_spread": 0.3}


def test_the_prior_figure_draws_one_bar_per_controller_and_case(captured):
    plots.plot_prior_sweeps([("five episodes", _prior_report(2, 3, 5)), ("one episode", _prior_report(3, 3, 1))],
                            "unused.png")
    ax = captured[0].axes[0]
    widths = [round(b.get_width(), 6) for b in ax.patches]
    # per controller, one bar per case; the single-episode case has no "all episodes" bar
    assert widths == [0.5, 0.75, 0.75, 0.25, 0.25, 0.5, 0.5, 1.0, 1.0]
    assert [t.get_text() for t in ax.get_legend().get_texts()][:2] == ["SOL + prior, first episode",
                                                                       "SOL + prior, all episodes"]


def test_the_prior_figure_refuses_a_sweep_without_a_prior():
    with pytest.raises(ParameterError, match="'bare' is not a sweep with a wrong prior.*--prior-spread"):
        plots.plot_prior_sweeps([("bare", {"seeds": 4, "runs": [], "regulated": 4})], "unused.png")
