"""The test lab's procedures around the models: what a chassis-dyno lab does with a vehicle and its runs.

Modules: `wltc` (UN GTR 15 Annex 1: class, downscaling, capped speed, the assigned cycle), `metrics`
(GTR 15 drive-quality indices, SAE J2951 and the trace's tolerance band: a leaf the models use too),
`coastdown` (coast-down fit), `dyno_setting` (the dyno's road-load setting), `measured` (measured runs
read from CSV), `synthetic` (made measured runs for the examples and tests), `validation` (model against
test), `calibration` (parameter fit to measured runs), `targets` (the study's figures as targets),
`checks` (the derived figures and the conflicts `twin check` prints).

This package file imports nothing: `twin.lab.metrics` stays light for the models that import it.
"""
