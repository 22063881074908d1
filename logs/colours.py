"""The colours every view shares — plots, the HTML report and Rerun — kept apart from
the drawing code so that a command can use them without importing matplotlib."""
from __future__ import annotations

# One colour per vehicle of an operation, in every plot and in Rerun: tab10's order.
VEHICLE_RGB = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
               (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))

# Target classes in colours no flight line uses (tab10 takes C0..C9 for the flights):
# black ring white (undetectable), light blue, gold, deep green, and each with its own
# marker. Keys in rank order, worst first (logs.dri.DRI_CLASSES).
DRI_STYLE = {"undetectable": ("#ffffff", "X"), "detectable": ("#9ecae1", "o"), "recognizable": ("#fdd835", "D"),
             "identifiable": ("#1b5e20", "s")}
DRI_COLOURS = {cls: colour for cls, (colour, _) in DRI_STYLE.items()}


def vehicle_colour(vehicle: int) -> tuple[int, int, int]:
    return VEHICLE_RGB[(vehicle - 1) % len(VEHICLE_RGB)]
