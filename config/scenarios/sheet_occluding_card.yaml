name: sheet_occluding_card
description: sheet_pull_right with a card covering about half of the sheet (the vise side) from 4 s to 8 s.
object: {kind: sheet}
camera: {stride: 14}
goal: {translation: [[0.0, -0.03, 0.02]]}
events: [{kind: occluder, start: 4.0, end: 8.0, center: [-0.045, 0.0, 0.12], size: [0.07, 0.16]}]
duration: 30.0
# over DDS the simulation runs slower than real time (a 4 s card can last 5 s of servo ticks):
# hold long enough that the card is never taken for a lasting change
servo: {gate.max_hold: 8.0}
