#!/usr/bin/env bash
# Every benchmark table of the README, from scratch, into results/ and then docs/.
# Run from the repository root after `make install`: bash docs/make_benchmarks.sh
# On this project's 2-core machine it takes about an hour (the oracle and gpc:authors_code
# take about 20 s of decisions per run); an interrupted run resumes
# where it stopped (each finished run is kept in results/NAME/runs/).
set -euo pipefail
cd "$(dirname "$0")/.."
bench=".venv/bin/tactile-explore benchmark"
common=(--runs 10 --contacts 150 --jobs 2)
test_family="random-test:0,random-test:1,random-test:2,random-test:3,random-test:4"

# The paper's protocol: six objects x three agents x 10 runs x 150 contacts.
$bench --objects all --agents random,gpr,gpc "${common[@]}" --out results/paper_benchmark

# Every agent on the same seeds, the GP agents without their border prior (the first version) too.
$bench --objects all "${common[@]}" --out results/all_agents_benchmark \
    --agents random,gpr,gpc,gpr:no_border_prior,gpc:no_border_prior,gpc:authors_code,grid,oracle,learned

# The procedural test family (shapes no agent was tuned or trained on).
$bench --objects "$test_family" --agents random,gpr,gpc,grid,learned "${common[@]}" \
    --out results/test_family_benchmark

# Robustness: the paper's protocol with the fingertip reported, with 1 mm contact noise, with random pose.
$bench --objects all --agents random,gpr,gpc "${common[@]}" --out results/robust_fingertip \
    --env-kwargs contact_report=fingertip
$bench --objects all --agents random,gpr,gpc "${common[@]}" --out results/robust_noise_1mm \
    --env-kwargs contact_noise_m=0.001
$bench --objects all --agents random,gpr,gpc "${common[@]}" --out results/robust_random_pose \
    --env-kwargs random_pose=True

# The distilled explorer, `learned` with no path until the fine-tuned one below was shipped; the
# committed docs/unseen_meshes_benchmark and docs/distilled_* were made then, as `learned`.
distilled="learned:agents/policies/distilled_explorer.pt"

# Meshes no agent was trained or tuned on: eight meshes that ship with pybullet (pybullet_data),
# copied into results/unseen_meshes/ and checked by SHA-256 (docs/unseen_meshes.py).
$bench --objects "$(.venv/bin/python docs/unseen_meshes.py)" --agents "random,gpr,gpc,grid,$distilled" "${common[@]}" \
    --out results/unseen_meshes_benchmark

for name in paper_benchmark all_agents_benchmark test_family_benchmark robust_fingertip robust_noise_1mm \
    robust_random_pose unseen_meshes_benchmark; do
    mkdir -p "docs/$name"
    cp "results/$name/summary.md" "results/$name/summary.json" "results/$name/rmse_curves.png" \
        "results/$name/contact_locations.png" "docs/$name/"
    gzip -9 -n -c "results/$name/results.csv" > "docs/$name/results.csv.gz"
done

# The distilled explorer on the same seeds, merged beside the
# fixed agents measured above (docs/merge_benchmarks.py checks that the seeds agree). The
# all-agents and test-family runs above measured `learned` when it still meant the PPO policy
# (now learned:agents/policies/ppo_tactile.pt): their `learned` rows are renamed ppo first.
merge=".venv/bin/python docs/merge_benchmarks.py"
$bench --objects all --agents "$distilled" "${common[@]}" --out results/distilled_alone_paper_objects
$bench --objects "$test_family" --agents "$distilled" "${common[@]}" --out results/distilled_alone_test_family
$bench --objects all --agents "$distilled" "${common[@]}" --out results/distilled_alone_noise_1mm \
    --env-kwargs contact_noise_m=0.001
$bench --objects all --agents "$distilled" "${common[@]}" --out results/distilled_alone_random_pose \
    --env-kwargs random_pose=True
$merge results/ppo_paper_objects results/all_agents_benchmark/results.csv --rename learned=ppo \
    --drop gpr:no_border_prior gpc:no_border_prior gpc:authors_code
$merge results/ppo_test_family results/test_family_benchmark/results.csv --rename learned=ppo
$merge docs/distilled_paper_objects results/ppo_paper_objects/results.csv \
    results/distilled_alone_paper_objects/results.csv --rename "$distilled=distilled"
$merge docs/distilled_test_family results/ppo_test_family/results.csv \
    results/distilled_alone_test_family/results.csv --rename "$distilled=distilled"
$merge docs/distilled_noise_1mm results/robust_noise_1mm/results.csv \
    results/distilled_alone_noise_1mm/results.csv --rename "$distilled=distilled"
$merge docs/distilled_random_pose results/robust_random_pose/results.csv \
    results/distilled_alone_random_pose/results.csv --rename "$distilled=distilled"
for name in distilled_paper_objects distilled_test_family distilled_noise_1mm distilled_random_pose; do
    gzip -9 -n -f "docs/$name/results.csv"
done

# The shipped explorer (`learned` with no path): the distilled one fine-tuned by MaskablePPO
# (python -m train.finetune, 20,480 steps, then resumed to 40,448), and the 20,480-step net shipped
# before it, on the same seeds, merged beside the fixed agents and the distilled net measured above.
# (The committed finetuned_20k rows were run as `learned` when that net was shipped.)
finetuned_20k="learned:agents/policies/finetuned_explorer_20k_steps.pt"
$bench --objects all --agents "learned,$finetuned_20k" "${common[@]}" --out results/finetuned_alone_paper_objects
$bench --objects "$test_family" --agents "learned,$finetuned_20k" "${common[@]}" \
    --out results/finetuned_alone_test_family
$bench --objects "$(.venv/bin/python docs/unseen_meshes.py)" --agents "learned,$finetuned_20k" "${common[@]}" \
    --out results/finetuned_alone_unseen_meshes
$bench --objects all --agents "learned,$finetuned_20k" "${common[@]}" --out results/finetuned_alone_noise_1mm \
    --env-kwargs contact_noise_m=0.001
$bench --objects all --agents "learned,$finetuned_20k" "${common[@]}" --out results/finetuned_alone_random_pose \
    --env-kwargs random_pose=True
for name in paper_objects test_family noise_1mm random_pose; do
    $merge "docs/finetuned_$name" "docs/distilled_$name/results.csv.gz" "results/finetuned_alone_$name/results.csv" \
        --rename learned=finetuned "$finetuned_20k=finetuned_20k"
done
$merge docs/finetuned_unseen_meshes results/unseen_meshes_benchmark/results.csv \
    results/finetuned_alone_unseen_meshes/results.csv --rename learned=finetuned "$distilled=distilled" \
    "$finetuned_20k=finetuned_20k"
for name in finetuned_paper_objects finetuned_test_family finetuned_unseen_meshes finetuned_noise_1mm \
    finetuned_random_pose; do
    gzip -9 -n -f "docs/$name/results.csv"
done
