"""Hyperparameter tuning with Optuna (``facl-nav tune``): the search spaces
(:mod:`~facl_nav.tune.spaces`), the study (:mod:`~facl_nav.tune.study`) and the command
(:mod:`~facl_nav.tune.commands`). Needs the ``tune`` extra (``pip install
'facl-nav[tune]'``)."""
