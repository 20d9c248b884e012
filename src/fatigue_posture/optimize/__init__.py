"""The optimization layer: NLP records, posture constraints, endurance and max-load problems, solving.

* :mod:`.nlp` — :class:`~.nlp.Layout` (named vector blocks) and :class:`~.nlp.BuiltNLP`;
* :mod:`.posture` — bounds and constraints of a held posture (Eq. 26–30, 36–38);
* :mod:`.endurance` — building the paper and converged endurance NLPs and the held-forever check;
* :mod:`.feasibility` — naming the constraint an infeasible task cannot meet;
* :mod:`.solve` — multi-start solving with the exact re-check;
* :mod:`.maxload` — the heaviest box for a required time;
* :mod:`.session` — a model with its built NLPs, reused.
"""
