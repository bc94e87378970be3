#!/usr/bin/env bash
# The seed spread of the 60-shape distillation recipe (docs/learned_explorer_experiments.md): train seeds 1
# and 2 with train/hyperparams/distill_60_shapes.yml, score them and seed 0 (the file
# agents/policies/distilled_explorer_60_shapes.pt) and the 1,000-shape explorer on the same
# validation episodes, benchmark seeds 1 and 2 on the paper objects and the test family, and merge
# them beside gpc and seed 0. Run from the repository root after `make install` and
# docs/make_benchmarks.sh. The committed docs/distilled_seeds_* were made while seed 0 was the
# shipped `learned`, from its rows of docs/distilled_*; here seed 0 is benchmarked by its file.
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
        --config train/hyperparams/distill_60_shapes.yml --seed "$seed" --out "runs/distill_seed$seed"
    cp "runs/distill_seed$seed/policy.pt" "results/candidates/seed$seed.pt"
    cp "runs/distill_seed$seed/policy.json" "results/candidates/seed$seed.json"
done
seed0="learned:agents/policies/distilled_explorer_60_shapes.pt"
candidates="learned:results/candidates/seed1.pt,learned:results/candidates/seed2.pt"
# Selection: the same validation episodes for every candidate (train-family shapes outside the
# pools), gpc beside them for scale.
$bench --objects random:1000-1009 --agents "$seed0,$candidates,learned,gpc" --runs 4 --contacts 150 \
    --jobs 2 --out results/selection
$bench --objects all --agents "$seed0,$candidates" "${common[@]}" --out results/seeds_paper_objects
$bench --objects "$test_family" --agents "$seed0,$candidates" "${common[@]}" --out results/seeds_test_family
renames=(--rename "$seed0=distilled_seed0" learned:results/candidates/seed1.pt=distilled_seed1
    learned:results/candidates/seed2.pt=distilled_seed2)
$merge docs/distilled_seeds_paper_objects docs/distilled_paper_objects/results.csv.gz \
    results/seeds_paper_objects/results.csv "${renames[@]}" --drop random gpr grid oracle ppo distilled
$merge docs/distilled_seeds_test_family docs/distilled_test_family/results.csv.gz \
    results/seeds_test_family/results.csv "${renames[@]}" --drop random gpr grid ppo distilled
for name in distilled_seeds_paper_objects distilled_seeds_test_family; do
    gzip -9 -n -f "docs/$name/results.csv"
done

# Seeds 1 and 2 of the shipped 1,000-shape recipe (train/hyperparams/distill.yml), scored on the
# same validation episodes and benchmarked like the others, merged beside gpc and the shipped net.
for seed in 1 2; do
    [ -f "runs/distill1000_seed$seed/policy.pt" ] || .venv/bin/python -m train --algo distill --n-jobs 2 \
        --seed "$seed" --out "runs/distill1000_seed$seed"
    cp "runs/distill1000_seed$seed/policy.pt" "results/candidates/pool_seed$seed.pt"
    cp "runs/distill1000_seed$seed/policy.json" "results/candidates/pool_seed$seed.json"
done
pool_candidates="learned:results/candidates/pool_seed1.pt,learned:results/candidates/pool_seed2.pt"
$bench --objects random:1000-1009 --agents "$pool_candidates" --runs 4 --contacts 150 --jobs 2 \
    --out results/selection_pool_seeds
$bench --objects all --agents "$pool_candidates" "${common[@]}" --out results/pool_seeds_paper_objects
$bench --objects "$test_family" --agents "$pool_candidates" "${common[@]}" --out results/pool_seeds_test_family
pool_renames=(--rename learned:results/candidates/pool_seed1.pt=distilled_1000_seed1
    learned:results/candidates/pool_seed2.pt=distilled_1000_seed2 distilled=distilled_1000_seed0)
$merge docs/distilled_1000_seeds_paper_objects docs/distilled_paper_objects/results.csv.gz \
    results/pool_seeds_paper_objects/results.csv "${pool_renames[@]}" --drop random gpr grid oracle ppo
$merge docs/distilled_1000_seeds_test_family docs/distilled_test_family/results.csv.gz \
    results/pool_seeds_test_family/results.csv "${pool_renames[@]}" --drop random gpr grid ppo
for name in distilled_1000_seeds_paper_objects distilled_1000_seeds_test_family; do
    gzip -9 -n -f "docs/$name/results.csv"
done
