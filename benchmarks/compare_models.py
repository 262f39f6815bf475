"""JSBSim against the point-mass model (testbed.model_check): the largest differences over
30 s of flight, for each condition of tests/test_model_agreement.py. Prints one JSON
object per condition, then a summary line.

    python benchmarks/compare_models.py
"""

import json

from testbed.model_check import CASES, compare


def main():
    results = {}
    for name, case in CASES.items():
        results[name] = {k: round(v, 4) for k, v in compare(*case).items()}
        print(json.dumps({"case": name, **results[name]}))
    worst = {k: max(r[k] for r in results.values()) for k in next(iter(results.values()))}
    print(json.dumps({"case": "model-agreement", "worst": worst}))


if __name__ == "__main__":
    main()
