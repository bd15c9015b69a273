"""Figures a person reads: a title with the profile and design, legends off the data."""

from __future__ import annotations

from hydro_press_control.plots import overview_figure, profile_title, tracking_figure
from hydro_press_control.profiles import SetpointProfile, load_profile
from hydro_press_control.simulation import simulate


def test_every_figure_says_which_profile_and_design_it_shows() -> None:
    runs = [simulate(load_profile("mild"), mode=mode) for mode in ("smooth", "lowpass")]
    for figure in (overview_figure(runs), tracking_figure(runs)):
        title = figure.get_suptitle().replace("\n", " ")
        assert title.startswith("mild: ") and "10 -> 30 bar" in title
        assert "control law dob" in title and "governor smooth, lowpass" in title


def test_a_profile_without_a_description_is_titled_by_its_name() -> None:
    assert profile_title("my", "") == "my"
    run = simulate(SetpointProfile("my", 1e6, 0.05), mode="none")
    assert tracking_figure([run]).get_suptitle().startswith("my  (")


def test_legends_stand_outside_the_data_and_coinciding_runs_both_show() -> None:
    runs = [simulate(load_profile("mild"), mode=mode) for mode in ("nominal", "lowpass")]
    figure = overview_figure(runs)
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    legends = 0
    for axis in figure.axes:
        legend = axis.get_legend()
        if legend is None:
            continue
        legends += 1
        assert legend.get_window_extent(renderer).x0 >= axis.get_window_extent(renderer).x1
        styles = [
            line.get_linestyle()
            for line in axis.get_lines()
            if line.get_label() in ("nominal", "lowpass")
        ]
        assert len(set(styles)) == len(styles) == 2  # a dash-dot line over a solid one
    assert legends >= 4
