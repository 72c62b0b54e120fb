"""The robot asks for help: a predictor of interventions from the round datasets' class labels.

``targets`` turns a dataset's classes into positive and negative frames at a horizon, ``frames`` reads
them with their observations, ``model`` is the small classifier (a ``save_pretrained`` folder),
``metrics`` scores it, ``training`` fits and reports it, and ``help`` gates a deployment on it
(docs/risk.md).
"""
