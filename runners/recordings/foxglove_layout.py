"""The Foxglove layout for a ball-on-plate run, live or from its MCAP log (foxglove-sdk's layouts).

Left, the 3D panel in frame `world`: /scene's entities (the arm, the plate, the ball, the target)
and the /tf frames. Right, three plots: the ball's x and y against the reference's (mm on the
plate frame, m, from /X_true and /r), and the plate's tilt (/plate/tilt, rad). The
topics are runners.recordings.rostopics'; `python -m plateflow.runners.recordings.foxglove_layout` prints the JSON that Foxglove's Layouts menu
imports (the repository keeps it as examples/foxglove-layout.json).
"""

from __future__ import annotations


def layout_json() -> str:
    from foxglove import layouts as fl

    from .rostopics import SCENE_TOPIC, TILT_TOPIC

    def series(path, label, style="solid"):
        return fl.PlotSeries(value=path, label=label, line_style=style, timestamp_method="headerStamp")

    three_d = fl.ThreeDeePanel(title="rig", config=fl.ThreeDeeConfig(
        fixed_frame="world", follow_tf="world", topics={SCENE_TOPIC: fl.BaseRendererRosMarkerTopicSettings(visible=True)}))
    ball = [fl.PlotPanel(title=f"ball {axis} (m)", config=fl.PlotConfig(paths=[
        series(f"/X_true.point.{axis}", f"ball {axis}"), series(f"/r.point.{axis}", f"reference {axis}", "dashed")]))
        for axis in "xy"]
    tilt = fl.PlotPanel(title="plate tilt (rad)", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{TILT_TOPIC}.data", label="tilt")]))
    plots = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=p) for p in (*ball, tilt)])
    content = fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=1.2, content=three_d),
                                                        fl.SplitItem(content=plots)])
    return fl.Layout(content=content).to_json()


if __name__ == "__main__":  # python -m plateflow.runners.recordings.foxglove_layout > examples/foxglove-layout.json
    print(layout_json())
