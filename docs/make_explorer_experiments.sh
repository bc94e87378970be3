#!/usr/bin/env bash
# Two attempts to improve the distilled explorer (README, "Learned explorers"), each scored on the
# validation episodes that chose it (train-family shapes random:1000-1009, 4 runs, the same
# episodes for every agent), never on the held-out sets:
#   1. two more DAgger rounds of its run (train/hyperparams/distill.yml, seed 0), by
#      resuming a copy of it with --rounds 4; the run keeps the round its own validation prefers;
#   2. MaskablePPO fine-tuning from that net, 20,000 steps (python -m train.finetune); it
#      improved the validation score and then the held-out sets, and is the shipped `learned` now.
# Then what the recipe's draw changes, reported beside them: 3. and 4. the same commands with two
# torch threads (seeds 0 and 1), 5. the fine-tuning with another seed.
# Run from the repository root after `make install`; the shipped run is trained first where
# runs/distill_pool is missing. On this project's 2-core machine the extension took 21 minutes and
# the fine-tuning about 10, the scoring under a minute each.
set -euo pipefail
cd "$(dirname "$0")/.."
python=.venv/bin/python
bench=".venv/bin/tactile-explore benchmark"
validation=(--objects random:1000-1009 --runs 4 --contacts 150 --jobs 2)
mkdir -p results/candidates
[ -f runs/distill_pool/policy.pt ] || $python -m train --algo distill --n-jobs 2 --out runs/distill_pool
if [ ! -f runs/distill_pool_4rounds/policy.pt ] || [ ! -d runs/distill_pool_4rounds/shards/round03 ]; then
    rm -rf runs/distill_pool_4rounds
    cp -r runs/distill_pool runs/distill_pool_4rounds
    $python -m train --algo distill --resume --rounds 4 --n-jobs 2 --out runs/distill_pool_4rounds
fi
cp runs/distill_pool_4rounds/policy.pt results/candidates/extended_round2.pt
cp runs/distill_pool_4rounds/policy.json results/candidates/extended_round2.json
[ -f runs/finetune/finetuned.pt ] || $python -m train.finetune --init runs/distill_pool/policy.pt --out runs/finetune
$bench "${validation[@]}" --agents learned:results/candidates/extended_round2.pt --out results/selection_extended
$bench "${validation[@]}" --agents learned:runs/finetune/finetuned.pt --out results/selection_finetune
# The net both started from (`learned` until the fine-tuned one was shipped) and gpc on the same
# episodes, scored beside them; docs/explorer_selection/ holds the three results files.
$bench "${validation[@]}" --agents learned:agents/policies/distilled_explorer.pt,gpc --out results/selection_distilled
$python docs/selection_score.py results/selection_extended/results.csv results/selection_finetune/results.csv \
    results/selection_distilled/results.csv

# 3. The same two commands with two torch threads for the distillation's fits and the fine-tuning's
#    updates (`make explorer EXPLORER_TORCH_THREADS=2`): faster, and a different draw of the recipe
#    (the weights depend on the threads). Scored on the same validation episodes, then, reported
#    only, on the paper objects, the test family and the unseen meshes, merged beside the agents
#    of docs/finetuned_*; the two nets, their scores and results are in docs/explorer_two_threads/.
[ -f runs/distill_2threads/policy.pt ] ||
    $python -m train --algo distill --n-jobs 2 --torch-threads 2 --out runs/distill_2threads
[ -f runs/finetune_2threads/finetuned.pt ] || $python -m train.finetune --init runs/distill_2threads/policy.pt \
    --out runs/finetune_2threads --torch-threads 2
two=docs/explorer_two_threads
mkdir -p "$two"
for suffix in pt json; do
    cp "runs/distill_2threads/policy.$suffix" "$two/distilled.$suffix"
    cp "runs/finetune_2threads/finetuned.$suffix" "$two/finetuned.$suffix"
done
agents="learned:$two/distilled.pt,learned:$two/finetuned.pt"
$bench "${validation[@]}" --agents "$agents" --out results/selection_two_threads
$python docs/selection_score.py results/selection_two_threads/results.csv
gzip -9 -n -c results/selection_two_threads/results.csv > "$two/validation.csv.gz"
common=(--runs 10 --contacts 150 --jobs 2)
test_family="random-test:0,random-test:1,random-test:2,random-test:3,random-test:4"
$bench --objects all --agents "$agents" "${common[@]}" --out results/two_threads_paper_objects
$bench --objects "$test_family" --agents "$agents" "${common[@]}" --out results/two_threads_test_family
$bench --objects "$($python docs/unseen_meshes.py)" --agents "$agents" "${common[@]}" \
    --out results/two_threads_unseen_meshes
for name in paper_objects test_family unseen_meshes; do
    $python docs/merge_benchmarks.py "results/two_threads_merged_$name" "docs/finetuned_$name/results.csv.gz" \
        "results/two_threads_$name/results.csv" --rename "learned:$two/distilled.pt=distilled_two_threads" \
        "learned:$two/finetuned.pt=finetuned_two_threads"
    cp "results/two_threads_merged_$name/summary.md" "$two/$name.md"
    gzip -9 -n -c "results/two_threads_$name/results.csv" > "$two/$name.csv.gz"
done

# 4. One more two-thread distillation, seed 1 (no fine-tuning), scored and benchmarked the same way:
#    the spread of the recipe's draws (README, "Learned explorers"). docs/explorer_two_threads/seed1_*.
[ -f runs/distill_2threads_seed1/policy.pt ] || $python -m train --algo distill --n-jobs 2 --torch-threads 2 \
    --seed 1 --out runs/distill_2threads_seed1
for suffix in pt json; do
    cp "runs/distill_2threads_seed1/policy.$suffix" "$two/seed1_distilled.$suffix"
done
seed1="learned:$two/seed1_distilled.pt"
$bench "${validation[@]}" --agents "$seed1" --out results/selection_two_threads_seed1
$python docs/selection_score.py results/selection_two_threads_seed1/results.csv
gzip -9 -n -c results/selection_two_threads_seed1/results.csv > "$two/seed1_validation.csv.gz"
$bench --objects all --agents "$seed1" "${common[@]}" --out results/two_threads_seed1_paper_objects
$bench --objects "$test_family" --agents "$seed1" "${common[@]}" --out results/two_threads_seed1_test_family
for name in paper_objects test_family; do
    $python docs/merge_benchmarks.py "results/two_threads_seed1_merged_$name" "docs/finetuned_$name/results.csv.gz" \
        "results/two_threads_seed1_$name/results.csv" --rename "$seed1=distilled_two_threads_seed1"
    cp "results/two_threads_seed1_merged_$name/summary.md" "$two/seed1_$name.md"
    gzip -9 -n -c "results/two_threads_seed1_$name/results.csv" > "$two/seed1_$name.csv.gz"
done

# 5. The fine-tuning's seed spread: the shipped command (section 1's fine-tuning) with --seed 1 from
#    the shipped distilled net, scored on the same validation episodes and, reported only, on the
#    paper objects and the test family. docs/explorer_finetune_seeds/.
[ -f runs/finetune_seed1/finetuned.pt ] || $python -m train.finetune --init agents/policies/distilled_explorer.pt \
    --out runs/finetune_seed1 --seed 1
seeds=docs/explorer_finetune_seeds
mkdir -p "$seeds"
cp runs/finetune_seed1/finetuned.pt "$seeds/seed1.pt"
cp runs/finetune_seed1/finetuned.json "$seeds/seed1.json"
finetune_seed1="learned:$seeds/seed1.pt"
$bench "${validation[@]}" --agents "$finetune_seed1" --out results/selection_finetune_seed1
$python docs/selection_score.py results/selection_finetune_seed1/results.csv
gzip -9 -n -c results/selection_finetune_seed1/results.csv > "$seeds/seed1_validation.csv.gz"
$bench --objects all --agents "$finetune_seed1" "${common[@]}" --out results/finetune_seed1_paper_objects
$bench --objects "$test_family" --agents "$finetune_seed1" "${common[@]}" --out results/finetune_seed1_test_family
for name in paper_objects test_family; do
    $python docs/merge_benchmarks.py "results/finetune_seed1_merged_$name" "docs/finetuned_$name/results.csv.gz" \
        "results/finetune_seed1_$name/results.csv" --rename "$finetune_seed1=finetuned_seed1"
    cp "results/finetune_seed1_merged_$name/summary.md" "$seeds/seed1_$name.md"
    gzip -9 -n -c "results/finetune_seed1_$name/results.csv" > "$seeds/seed1_$name.csv.gz"
done
