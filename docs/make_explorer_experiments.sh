#!/usr/bin/env bash
# Two attempts to improve the distilled explorer (docs/learned_explorer_experiments.md), each scored on the
# validation episodes that chose it (train-family shapes random:1000-1009, 4 runs, the same
# episodes for every agent), never on the held-out sets:
#   1. two more DAgger rounds of its run (train/hyperparams/distill.yml, seed 0), by
#      resuming a copy of it with --rounds 4; the run keeps the round its own validation prefers;
#   2. MaskablePPO fine-tuning from that net, 20,000 steps (python -m train.finetune); it
#      improved the validation score and then the held-out sets, and was shipped (resumed to 40,448
#      steps since, section 13, it is the shipped `learned` now).
# Then what the recipe's draw changes, reported beside them: 3. and 4. the same commands with two
# torch threads (seeds 0 and 1), 5. the fine-tuning with another seed; and two attempts to narrow
# that spread, 6. a cosine learning rate, 7. twice the states per round (height-field scans); and on
# that recipe's draws, 8. fine-tuning, 9. a third round, 10. averaged weights, 11. the fit's seed,
# 12. a choice among two fits in every round; 13. a longer fine-tuning of the shipped net; and
# 14. its discount (gamma), 15. its temperature and 16. its learning rate changed, and 17. their
# control, the shipped settings rerun on the machine that ran 14 to 16.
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
[ -f runs/finetune_20k/finetuned.pt ] || $python -m train.finetune --init runs/distill_pool/policy.pt --out runs/finetune_20k
$bench "${validation[@]}" --agents learned:results/candidates/extended_round2.pt --out results/selection_extended
$bench "${validation[@]}" --agents learned:runs/finetune_20k/finetuned.pt --out results/selection_finetune
# The net both started from (`learned` until the fine-tuned one was shipped) and gpc on the same
# episodes, scored beside them; docs/explorer_selection/ holds the three results files.
$bench "${validation[@]}" --agents learned:agents/policies/distilled_explorer.pt,gpc --out results/selection_distilled
$python docs/selection_score.py results/selection_extended/results.csv results/selection_finetune/results.csv \
    results/selection_distilled/results.csv

# Sections 3 to 5 score candidates the same way: on the validation episodes above, then, reported
# only, on held-out sets (10 runs, the benchmark's seeds), merged beside the agents of
# docs/finetuned_<set> (docs/merge_benchmarks.py checks the seeds).
common=(--runs 10 --contacts 150 --jobs 2)
test_family="random-test:0,random-test:1,random-test:2,random-test:3,random-test:4"

# score_on_validation AGENTS NAME FILE: the validation score of each agent, the results kept in FILE.
score_on_validation() {
    $bench "${validation[@]}" --agents "$1" --out "results/$2"
    $python docs/selection_score.py "results/$2/results.csv"
    gzip -9 -n -c "results/$2/results.csv" > "$3"
}

# report_heldout AGENTS NAME DEST RENAMES SET...: each SET (paper_objects, test_family,
# unseen_meshes) benchmarked into results/NAME_SET, merged (agents renamed by RENAMES, OLD=NEW
# words) into DEST<SET>.md, the runs kept in DEST<SET>.csv.gz.
report_heldout() {
    local agents=$1 name=$2 dest=$3 renames=$4 set objects
    shift 4
    for set in "$@"; do
        case $set in
            paper_objects) objects=all ;;
            test_family) objects=$test_family ;;
            unseen_meshes) objects=$($python docs/unseen_meshes.py) ;;
        esac
        $bench --objects "$objects" --agents "$agents" "${common[@]}" --out "results/${name}_$set"
        # shellcheck disable=SC2086 # one word per renaming
        $python docs/merge_benchmarks.py "results/${name}_merged_$set" "docs/finetuned_$set/results.csv.gz" \
            "results/${name}_$set/results.csv" --rename $renames
        cp "results/${name}_merged_$set/summary.md" "$dest$set.md"
        gzip -9 -n -c "results/${name}_$set/results.csv" > "$dest$set.csv.gz"
    done
}

# 3. The same two commands with two torch threads for the distillation's fits and the fine-tuning's
#    updates (`make explorer EXPLORER_TORCH_THREADS=2`): faster, and a different draw of the recipe
#    (the weights depend on the threads); the paper objects, the test family and the unseen meshes.
#    The two nets, their scores and results are in docs/explorer_two_threads/.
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
score_on_validation "learned:$two/distilled.pt,learned:$two/finetuned.pt" selection_two_threads "$two/validation.csv.gz"
report_heldout "learned:$two/distilled.pt,learned:$two/finetuned.pt" two_threads "$two/" \
    "learned:$two/distilled.pt=distilled_two_threads learned:$two/finetuned.pt=finetuned_two_threads" \
    paper_objects test_family unseen_meshes

# 4. One more two-thread distillation, seed 1 (no fine-tuning): the spread of the recipe's draws
#    (docs/learned_explorer_experiments.md). docs/explorer_two_threads/seed1_*.
[ -f runs/distill_2threads_seed1/policy.pt ] || $python -m train --algo distill --n-jobs 2 --torch-threads 2 \
    --seed 1 --out runs/distill_2threads_seed1
for suffix in pt json; do
    cp "runs/distill_2threads_seed1/policy.$suffix" "$two/seed1_distilled.$suffix"
done
score_on_validation "learned:$two/seed1_distilled.pt" selection_two_threads_seed1 "$two/seed1_validation.csv.gz"
report_heldout "learned:$two/seed1_distilled.pt" two_threads_seed1 "$two/seed1_" \
    "learned:$two/seed1_distilled.pt=distilled_two_threads_seed1" paper_objects test_family

# 5. The fine-tuning's seed spread: the shipped command (section 1's fine-tuning) with --seed 1 from
#    the shipped distilled net; the paper objects and the test family. docs/explorer_finetune_seeds/.
[ -f runs/finetune_seed1/finetuned.pt ] || $python -m train.finetune --init agents/policies/distilled_explorer.pt \
    --out runs/finetune_seed1 --seed 1
seeds=docs/explorer_finetune_seeds
mkdir -p "$seeds"
cp runs/finetune_seed1/finetuned.pt "$seeds/seed1.pt"
cp runs/finetune_seed1/finetuned.json "$seeds/seed1.json"
score_on_validation "learned:$seeds/seed1.pt" selection_finetune_seed1 "$seeds/seed1_validation.csv.gz"
report_heldout "learned:$seeds/seed1.pt" finetune_seed1 "$seeds/seed1_" "learned:$seeds/seed1.pt=finetuned_seed1" \
    paper_objects test_family

# distill_seeds CONFIG RUN DEST SEED...: two-thread distillations of CONFIG, one per SEED
# (runs/RUN_s<SEED>), their nets copied to DEST/seed<SEED>_distilled.{pt,json}, then all scored on
# the validation episodes.
distill_seeds() {
    local config=$1 run=$2 dest=$3 seed agents=""
    shift 3
    mkdir -p "$dest"
    for seed in "$@"; do
        [ -f "runs/${run}_s$seed/policy.pt" ] || $python -m train --algo distill --config "$config" \
            --n-jobs 2 --torch-threads 2 --seed "$seed" --out "runs/${run}_s$seed"
        for suffix in pt json; do
            cp "runs/${run}_s$seed/policy.$suffix" "$dest/seed${seed}_distilled.$suffix"
        done
        agents+="${agents:+,}learned:$dest/seed${seed}_distilled.pt"
    done
    score_on_validation "$agents" "selection_$run" "$dest/validation.csv.gz"
}

# 6. A cosine learning rate in each round's fit (train/hyperparams/distill_cosine.yml; the shipped
#    recipe's otherwise), two torch threads, seeds 0 and 1, distillation only: does annealing narrow
#    the spread of the recipe's draws? Scored on the validation episodes only. docs/explorer_cosine/.
distill_seeds train/hyperparams/distill_cosine.yml distill_cosine_2t docs/explorer_cosine 0 1

# 7. Twice the states per round, each training shape scanned by the height field
#    (train/hyperparams/distill_more_data.yml), two torch threads, seeds 0 to 9 (8 and 9 added after
#    make explorer-fast took three draws, to check that choice on more draws), distillation only:
#    do more states narrow the spread, and how often does the best of two or three draws by
#    validation (make explorer-fast: python -m train.best_of_seeds --seeds 0 1 2) beat gpc? Scored on the
#    validation episodes, then, reported only, on the held-out sets; docs/seed_pairs.py reads
#    both (seed_pairs.txt). docs/explorer_more_data/.
more=docs/explorer_more_data
more_seeds=(0 1 2 3 4 5 6 7 8 9)
distill_seeds train/hyperparams/distill_more_data.yml distill_more_2t "$more" "${more_seeds[@]}"
agents="" renames=""
for seed in "${more_seeds[@]}"; do
    agents+="${agents:+,}learned:$more/seed${seed}_distilled.pt"
    renames+="${renames:+ }learned:$more/seed${seed}_distilled.pt=more_data_seed$seed"
done
report_heldout "$agents" more_data "$more/" "$renames" paper_objects test_family unseen_meshes
$python docs/seed_pairs.py --dir "$more" | tee "$more/seed_pairs.txt"

# 8. MaskablePPO fine-tuning (section 1's command, two torch threads as these draws were trained)
#    from the two more-states draws of the best validation scores, seeds 7 and 1: does it improve
#    them as it did the shipped net? Scored on the validation episodes only. docs/explorer_more_data/.
finetuned_agents=""
for seed in 7 1; do
    [ -f "runs/finetune_more_s$seed/finetuned.pt" ] || $python -m train.finetune \
        --init "$more/seed${seed}_distilled.pt" --out "runs/finetune_more_s$seed" --torch-threads 2
    for suffix in pt json; do
        cp "runs/finetune_more_s$seed/finetuned.$suffix" "$more/seed${seed}_finetuned.$suffix"
    done
    finetuned_agents+="${finetuned_agents:+,}learned:$more/seed${seed}_finetuned.pt"
done
score_on_validation "$finetuned_agents" selection_finetune_more "$more/finetuned_validation.csv.gz"

# 9. A third round (a second DAgger round, 2,000 more steps) on copies of the more-states runs of
#    seeds 1, 7 and 2, by resuming them with --rounds 3 (as section 1 extended the shipped run): does
#    it improve or steady the draws? Each run keeps the round its own validation prefers; their
#    evaluations.csv files are copied to docs/explorer_more_data/third_round/.
for seed in 1 7 2; do
    if [ ! -f "runs/distill_more3_2t_s$seed/models/round02.pt" ]; then
        rm -rf "runs/distill_more3_2t_s$seed"
        cp -r "runs/distill_more_2t_s$seed" "runs/distill_more3_2t_s$seed"
        $python -m train --algo distill --resume --rounds 3 --n-jobs 2 --torch-threads 2 \
            --out "runs/distill_more3_2t_s$seed"
    fi
    mkdir -p "$more/third_round"
    cp "runs/distill_more3_2t_s$seed/evaluations.csv" "$more/third_round/seed${seed}_evaluations.csv"
done

# 10. Averaging the weights over the last 1,000 steps of each round's fit (docs/refit_run.py
#     --tail-steps, which replays the runs' own fits on their shards and checks the replay against
#     their round-1 weights): is a draw's net a noisy point of the constant-rate fit? Seeds 2 and 1,
#     scored on the validation episodes only. docs/explorer_more_data/tail_average/.
averaged_agents=""
for seed in 2 1; do
    [ -f "$more/tail_average/seed$seed.pt" ] ||
        $python docs/refit_run.py "runs/distill_more_2t_s$seed" "$more/tail_average/seed$seed.pt" --tail-steps 1000
    averaged_agents+="${averaged_agents:+,}learned:$more/tail_average/seed$seed.pt"
done
score_on_validation "$averaged_agents" selection_tail_average "$more/tail_average/validation.csv.gz"

# 11. How much of the spread is the fit's? The same states, refitted with another draw's fit seed
#     (docs/refit_run.py --fit-seed: the initial weights, the held-out split, the batches and flips):
#     the states of the best draw (seed 7) with fit seeds 4, 0 and 1, and those of the worst (seed 4)
#     with fit seeds 7, 0 and 1. Scored on the validation episodes only. docs/explorer_more_data/fit_seed/.
refit_agents=""
for pair in 7:4 7:0 7:1 4:7 4:0 4:1; do
    data=${pair%:*} fit=${pair#*:}
    [ -f "$more/fit_seed/data${data}_fit$fit.pt" ] || $python docs/refit_run.py "runs/distill_more_2t_s$data" \
        "$more/fit_seed/data${data}_fit$fit.pt" --fit-seed "$fit"
    refit_agents+="${refit_agents:+,}learned:$more/fit_seed/data${data}_fit$fit.pt"
done
score_on_validation "$refit_agents" selection_fit_seed "$more/fit_seed/validation.csv.gz"

# 12. Choosing among fits (docs/fit_candidates.py): in each round, two fits of the same states from
#     the same start (candidate 0 the run's own fit seed, candidate 1 another), the one of the lower
#     score on the run's own validation episodes kept and, after round 0, used to collect round 1
#     (collected again where it is not the run's own). On the eight more-states draws (seeds 0 to
#     7). Since the choice read the episodes of runs 0 and 1 on random:1000-1009, every net is
#     scored on other train-family shapes, random:1010-1029 (2 runs each), never trained or chosen
#     on: the draws of section 7, the nets chosen here, and gpc. docs/explorer_more_data/fit_candidates/.
second_validation=(--objects random:1010-1029 --runs 2 --contacts 150 --jobs 2)
candidates_dir=$more/fit_candidates
mkdir -p "$candidates_dir"
candidate_agents="gpc" paired=()
for seed in 0 1 2 3 4 5 6 7; do
    [ -f "runs/fitcand/k2_s$seed/policy.pt" ] || $python docs/fit_candidates.py "runs/distill_more_2t_s$seed" \
        "runs/fitcand/k2_s$seed" --candidates 2 --n-jobs 2 --torch-threads 2
    for suffix in pt json; do
        cp "runs/fitcand/k2_s$seed/policy.$suffix" "$candidates_dir/seed${seed}_k2.$suffix"
    done
    cp "runs/fitcand/k2_s$seed/candidates.json" "$candidates_dir/seed${seed}_candidates.json"
    candidate_agents+=",learned:$more/seed${seed}_distilled.pt"
    # where both rounds kept candidate 0, the net is the draw's own file: it is scored once
    if ! cmp -s "$candidates_dir/seed${seed}_k2.pt" "$more/seed${seed}_distilled.pt"; then
        candidate_agents+=",learned:$candidates_dir/seed${seed}_k2.pt"
        paired+=(--paired "learned:$more/seed${seed}_distilled.pt=learned:$candidates_dir/seed${seed}_k2.pt")
    fi
done
$bench "${second_validation[@]}" --agents "$candidate_agents" --out results/second_validation_fit_candidates
$python docs/selection_score.py results/second_validation_fit_candidates/results.csv "${paired[@]}"
gzip -9 -n -c results/second_validation_fit_candidates/results.csv > "$candidates_dir/second_validation.csv.gz"
# Do the draws' validation scores agree with these shapes (rank correlation, pairs, picks)?
$python docs/second_validation.py
# The shipped nets on the same episodes, for reference (measured after the choice above). The
# committed file names the fine-tuned net `learned`: it was run when the 20,480-step net was shipped.
shipped_then=learned:agents/policies/finetuned_explorer_20k_steps.pt
$bench "${second_validation[@]}" --agents "$shipped_then,learned:agents/policies/distilled_explorer.pt" \
    --out results/second_validation_shipped
$python docs/selection_score.py results/second_validation_shipped/results.csv \
    results/second_validation_fit_candidates/results.csv --paired "gpc=$shipped_then" \
    --paired "learned:$more/seed1_distilled.pt=$shipped_then"
gzip -9 -n -c results/second_validation_shipped/results.csv > "$candidates_dir/second_validation_shipped.csv.gz"

# 13. Longer fine-tuning: section 1's fine-tuning run (20,480 steps) resumed to 40,000 steps
#     (`python -m train.finetune --resume --timesteps 40000`; the resume seeds the envs and torch
#     again and starts new episodes, so one 40,000-step run would take another path). Its
#     checkpoints every 5,120 steps are scored on the validation episodes, and the 20,480- and
#     40,448-step nets on section 12's second validation set. It improved both, and then the
#     held-out sets (docs/make_benchmarks.sh), so it is the shipped `learned` now
#     (agents/policies/finetuned_explorer.pt; the 20,480-step net, shipped before, stays as
#     agents/policies/finetuned_explorer_20k_steps.pt). `make explorer` runs the same two
#     fine-tuning commands. docs/explorer_finetune_long/.
long=runs/finetune_long
long_docs=docs/explorer_finetune_long
if [ ! -f "$long/finetuned.pt" ]; then
    rm -rf "$long"
    mkdir -p "$long/checkpoints"
    # the 20,480-step checkpoint alone, so that the resume starts there whatever else runs/finetune_20k holds
    cp runs/finetune_20k/checkpoints/model_20480_steps.zip "$long/checkpoints/"
    $python -m train.finetune --init runs/distill_pool/policy.pt --out "$long" --timesteps 40000 --resume
fi
mkdir -p results/finetune_long_nets "$long_docs"
checkpoint_agents=""
for steps in 10240 15360 20480 25600 30720 35840 40448; do
    checkpoint=runs/finetune_20k/checkpoints/model_${steps}_steps.zip
    [ "$steps" -gt 20480 ] && checkpoint=$long/checkpoints/model_${steps}_steps.zip
    [ -f "results/finetune_long_nets/steps_$steps.pt" ] || $python docs/export_checkpoint.py "$checkpoint" \
        runs/distill_pool/policy.pt "results/finetune_long_nets/steps_$steps.pt"
    checkpoint_agents+="${checkpoint_agents:+,}learned:results/finetune_long_nets/steps_$steps.pt"
done
score_on_validation "$checkpoint_agents" selection_finetune_long "$long_docs/checkpoints_validation.csv.gz"
$bench "${second_validation[@]}" \
    --agents learned:results/finetune_long_nets/steps_20480.pt,learned:results/finetune_long_nets/steps_40448.pt \
    --out results/second_validation_finetune_long
$python docs/selection_score.py results/second_validation_finetune_long/results.csv \
    --paired learned:results/finetune_long_nets/steps_20480.pt=learned:results/finetune_long_nets/steps_40448.pt
gzip -9 -n -c results/second_validation_finetune_long/results.csv > "$long_docs/second_validation.csv.gz"
# Then once more, from the 40,448-step checkpoint to 80,000 steps (80,384 trained; 16 min with this
# project's tests beside it for 5): its checkpoints about every 10,000 steps on the validation
# episodes. None scores better than the 40,448-step net, so it was not run further.
long80=runs/finetune_80k
if [ ! -f "$long80/finetuned.pt" ]; then
    rm -rf "$long80"
    mkdir -p "$long80/checkpoints"
    cp "$long/checkpoints/model_40448_steps.zip" "$long80/checkpoints/"
    $python -m train.finetune --init runs/distill_pool/policy.pt --out "$long80" --timesteps 80000 --resume
fi
checkpoint_agents=""
for steps in 50688 60928 71168 80384; do
    [ -f "results/finetune_long_nets/steps_$steps.pt" ] || $python docs/export_checkpoint.py \
        "$long80/checkpoints/model_${steps}_steps.zip" runs/distill_pool/policy.pt "results/finetune_long_nets/steps_$steps.pt"
    checkpoint_agents+="${checkpoint_agents:+,}learned:results/finetune_long_nets/steps_$steps.pt"
done
$bench "${validation[@]}" --agents "$checkpoint_agents" --out results/selection_finetune_80k
$python docs/selection_score.py results/selection_finetune_80k/results.csv results/selection_finetune_long/results.csv \
    --paired learned:results/finetune_long_nets/steps_40448.pt=learned:results/finetune_long_nets/steps_80384.pt
gzip -9 -n -c results/selection_finetune_80k/results.csv > "$long_docs/checkpoints_80k_validation.csv.gz"

# 14. The fine-tuning's discount: section 13's two commands (20,000 steps, then resumed to 40,000;
#     the shipped net's path) from the shipped distilled net with --gamma 0.95 instead of 0.99, to
#     weigh the early contacts more. The run's last net was the candidate, declared before scoring;
#     it is paired with the shipped net (section 13's 40,448-step net) on both validation sets. It
#     scored lower on the first (better at 25 and 50 contacts, worse at 100 and 150) and higher on
#     the second, so it was not run on the held-out sets. docs/explorer_finetune_gamma/.
gamma_run=runs/finetune_gamma095
gamma_docs=docs/explorer_finetune_gamma
if [ ! -f "$gamma_run/finetuned.pt" ]; then
    $python -m train.finetune --init agents/policies/distilled_explorer.pt --out "$gamma_run" --gamma 0.95
    $python -m train.finetune --init agents/policies/distilled_explorer.pt --out "$gamma_run" --gamma 0.95 \
        --timesteps 40000 --resume
fi
mkdir -p "$gamma_docs"
cp "$gamma_run/finetuned.pt" "$gamma_docs/gamma095.pt"
cp "$gamma_run/finetuned.json" "$gamma_docs/gamma095.json"
$bench "${validation[@]}" --agents "learned:$gamma_docs/gamma095.pt" --out results/selection_gamma095
$python docs/selection_score.py results/selection_gamma095/results.csv results/selection_finetune_long/results.csv \
    --paired learned:results/finetune_long_nets/steps_40448.pt=learned:$gamma_docs/gamma095.pt
gzip -9 -n -c results/selection_gamma095/results.csv > "$gamma_docs/validation.csv.gz"
$bench "${second_validation[@]}" --agents "learned:$gamma_docs/gamma095.pt" --out results/second_validation_gamma095
$python docs/selection_score.py results/second_validation_gamma095/results.csv \
    results/second_validation_finetune_long/results.csv \
    --paired learned:results/finetune_long_nets/steps_40448.pt=learned:$gamma_docs/gamma095.pt
gzip -9 -n -c results/second_validation_gamma095/results.csv > "$gamma_docs/second_validation.csv.gz"

# 15. The fine-tuning's temperature: section 14's commands with --temperature-mm 0.05 and 0.2
#     instead of 0.1 (gamma 0.99, as shipped). Each run's last net was its candidate, paired with
#     the shipped net on the validation episodes: 0.05 scored higher (worse), 0.2 level, so neither
#     went further. docs/explorer_finetune_temperature/.
temperature_docs=docs/explorer_finetune_temperature
mkdir -p "$temperature_docs"
for temperature in 005 020; do
    run=runs/finetune_temperature$temperature
    if [ ! -f "$run/finetuned.pt" ]; then
        $python -m train.finetune --init agents/policies/distilled_explorer.pt --out "$run" \
            --temperature-mm "0.${temperature:1}"
        $python -m train.finetune --init agents/policies/distilled_explorer.pt --out "$run" \
            --temperature-mm "0.${temperature:1}" --timesteps 40000 --resume
    fi
    cp "$run/finetuned.pt" "$temperature_docs/temperature$temperature.pt"
    cp "$run/finetuned.json" "$temperature_docs/temperature$temperature.json"
    agent=learned:$temperature_docs/temperature$temperature.pt
    $bench "${validation[@]}" --agents "$agent" --out "results/selection_temperature$temperature"
    $python docs/selection_score.py "results/selection_temperature$temperature/results.csv" \
        results/selection_finetune_long/results.csv \
        --paired "learned:results/finetune_long_nets/steps_40448.pt=$agent"
    gzip -9 -n -c "results/selection_temperature$temperature/results.csv" \
        > "$temperature_docs/temperature${temperature}_validation.csv.gz"
done

# 16. The fine-tuning's learning rate: section 14's commands with --learning-rate 3e-4 instead of
#     1e-4 (gamma 0.99, temperature 0.1, as shipped). Its last net, paired with the shipped net on
#     the validation episodes, scored higher (worse), so it went no further.
#     docs/explorer_finetune_learning_rate/.
rate_run=runs/finetune_learning_rate3e-4
rate_docs=docs/explorer_finetune_learning_rate
if [ ! -f "$rate_run/finetuned.pt" ]; then
    $python -m train.finetune --init agents/policies/distilled_explorer.pt --out "$rate_run" --learning-rate 3e-4
    $python -m train.finetune --init agents/policies/distilled_explorer.pt --out "$rate_run" --learning-rate 3e-4 \
        --timesteps 40000 --resume
fi
mkdir -p "$rate_docs"
cp "$rate_run/finetuned.pt" "$rate_docs/learning_rate3e-4.pt"
cp "$rate_run/finetuned.json" "$rate_docs/learning_rate3e-4.json"
$bench "${validation[@]}" --agents "learned:$rate_docs/learning_rate3e-4.pt" --out results/selection_learning_rate3e-4
$python docs/selection_score.py results/selection_learning_rate3e-4/results.csv \
    results/selection_finetune_long/results.csv \
    --paired "learned:results/finetune_long_nets/steps_40448.pt=learned:$rate_docs/learning_rate3e-4.pt"
gzip -9 -n -c results/selection_learning_rate3e-4/results.csv > "$rate_docs/learning_rate3e-4_validation.csv.gz"

# 17. The control of sections 14 to 16: the shipped net's two fine-tuning commands, its settings
#     unchanged, from the shipped distilled net, on the machine that ran those sections (an AMD
#     EPYC without AVX-512). On the earlier machines they gave the shipped net bit for bit; here
#     they gave another net (the last bits of the env differ, README "Reliability"), which is
#     scored on both validation sets and, reported only, on the held-out sets, and against which
#     sections 14 to 16 are paired too. docs/explorer_finetune_control/.
control_run=runs/finetune_control
control_docs=docs/explorer_finetune_control
if [ ! -f "$control_run/finetuned.pt" ]; then
    $python -m train.finetune --init agents/policies/distilled_explorer.pt --out "$control_run"
    $python -m train.finetune --init agents/policies/distilled_explorer.pt --out "$control_run" --timesteps 40000 --resume
fi
mkdir -p "$control_docs"
cp "$control_run/finetuned.pt" "$control_docs/control.pt"
cp "$control_run/finetuned.json" "$control_docs/control.json"
control=learned:$control_docs/control.pt
$bench "${validation[@]}" --agents "$control" --out results/selection_control
$python docs/selection_score.py results/selection_control/results.csv results/selection_finetune_long/results.csv \
    results/selection_gamma095/results.csv results/selection_temperature005/results.csv \
    results/selection_temperature020/results.csv results/selection_learning_rate3e-4/results.csv \
    --paired "learned:results/finetune_long_nets/steps_40448.pt=$control" \
    --paired "$control=learned:$gamma_docs/gamma095.pt" \
    --paired "$control=learned:$temperature_docs/temperature005.pt" \
    --paired "$control=learned:$temperature_docs/temperature020.pt" \
    --paired "$control=learned:$rate_docs/learning_rate3e-4.pt"
gzip -9 -n -c results/selection_control/results.csv > "$control_docs/validation.csv.gz"
$bench "${second_validation[@]}" --agents "$control" --out results/second_validation_control
$python docs/selection_score.py results/second_validation_control/results.csv \
    results/second_validation_finetune_long/results.csv results/second_validation_gamma095/results.csv \
    --paired "learned:results/finetune_long_nets/steps_40448.pt=$control" \
    --paired "$control=learned:$gamma_docs/gamma095.pt"
gzip -9 -n -c results/second_validation_control/results.csv > "$control_docs/second_validation.csv.gz"
report_heldout "$control" control "$control_docs/" "$control=control" paper_objects test_family unseen_meshes
