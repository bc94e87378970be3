#!/usr/bin/env bash
# The seed spread of the distillation recipe (README, "Learned explorers"): train seeds 1 and 2
# with the shipped config, benchmark them on the paper objects and the test family, and merge them
# beside gpc and the shipped explorer (seed 0). Run from the repository root after
# `make install` and docs/make_benchmarks.sh (for the shipped explorer's tables it merges with).
# On this project's 2-core machine the two trainings took 14 and 20 minutes, the benchmarks a few.
set -euo pipefail
cd "$(dirname "$0")/.."
bench=".venv/bin/tactile-explore benchmark"
merge=".venv/bin/python docs/merge_benchmarks.py"
common=(--runs 10 --contacts 150 --jobs 2)
test_family="random-test:0,random-test:1,random-test:2,random-test:3,random-test:4"
mkdir -p results/candidates
for seed in 1 2; do
    [ -f "runs/distill_seed$seed/policy.pt" ] || .venv/bin/python -m train --algo distill --n-jobs 2 \
        --seed "$seed" --out "runs/distill_seed$seed"
    cp "runs/distill_seed$seed/policy.pt" "results/candidates/seed$seed.pt"
    cp "runs/distill_seed$seed/policy.json" "results/candidates/seed$seed.json"
done
candidates="learned:results/candidates/seed1.pt,learned:results/candidates/seed2.pt"
# Selection: the same validation episodes for every candidate (train-family shapes outside the pool).
$bench --objects random:1000-1009 --agents "learned,$candidates" --runs 4 --contacts 150 --jobs 2 \
    --out results/selection_seeds
$bench --objects all --agents "$candidates" "${common[@]}" --out results/seeds_paper_objects
$bench --objects "$test_family" --agents "$candidates" "${common[@]}" --out results/seeds_test_family
renames=(--rename learned:results/candidates/seed1.pt=distilled_seed1
    learned:results/candidates/seed2.pt=distilled_seed2 distilled=distilled_seed0)
$merge docs/distilled_seeds_paper_objects docs/distilled_paper_objects/results.csv.gz \
    results/seeds_paper_objects/results.csv "${renames[@]}" --drop random gpr grid oracle ppo
$merge docs/distilled_seeds_test_family docs/distilled_test_family/results.csv.gz \
    results/seeds_test_family/results.csv "${renames[@]}" --drop random gpr grid ppo
for name in distilled_seeds_paper_objects distilled_seeds_test_family; do
    gzip -9 -n -f "docs/$name/results.csv"
done
