"""Evaluation: fixed dev/test pairs, the oracle's scores, trivial references and the harness."""

from cigan.evaluation.harness import evaluate, format_table
from cigan.evaluation.methods import BASELINES, DATA_REFERENCES, METHODS, REFERENCES, method_spec, method_options
from cigan.evaluation.pairs import EvaluationSet, evaluation_set

__all__ = ["BASELINES", "DATA_REFERENCES", "METHODS", "REFERENCES", "EvaluationSet", "evaluate", "evaluation_set",
           "format_table", "method_spec", "method_options"]
