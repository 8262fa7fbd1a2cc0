#!/usr/bin/env bash
# The study's test-block tables from the committed outputs (results/test_*_dD.json.gz and docs/results/test_*):
# results/test_d1.0.md and results/test_d0.5.md (test_followups_d*.md for the follow-ups, test_round2_d*.md and
# test_round3_d*.md to test_round9_d*.md for the second to ninth rounds), every recipe's seeds beside the shipped planner and the references,
# with paired sign tests over the episodes, Holm-corrected as one family per difficulty.
#   bash experiments/e2e_finetune/tables.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
R=experiments/e2e_finetune/results
PY=.venv/bin/python
REFS="pretrained=focalad-highway shipped=focalad-highway-ppo escape-rule idm-mobil-planner"
PAIRS="e2e:scene e2e:head e2e:shipped e2e:sparse-e2e e2e:sb3-bc e2e:pretrained e2e:escape-rule scene:head scene:shipped head:shipped"
# the follow-up recipes that passed the validation rule (README): their own family, so the first one's stays as it was
FOLLOWUPS="e2e-tokens scene-tokens"
FOLLOWUP_PAIRS="e2e-tokens:e2e scene-tokens:scene e2e-tokens:scene-tokens e2e-tokens:head e2e-tokens:sparse-e2e e2e-tokens:pretrained e2e-tokens:escape-rule"
# the second round (README): e2e-motion and scene-motion if they passed the validation rule, and (d) e2e-safe
ROUND2="e2e-motion scene-motion e2e-safe"
ROUND2_PAIRS="e2e-motion:e2e-tokens e2e-motion:scene-motion e2e-motion:head e2e-motion:sparse-e2e e2e-motion:pretrained e2e-motion:escape-rule e2e-safe:head e2e-safe:shipped e2e-safe:pretrained"
# the third round (README): the learned gap reading; every arm is named, none gated
ROUND3="e2e-gaps scene-gaps e2e-gaps-safe"
ROUND3_PAIRS="e2e-gaps:e2e-motion e2e-gaps:scene-gaps e2e-gaps:head e2e-gaps:sparse-e2e e2e-gaps:pretrained scene-gaps:scene-motion e2e-gaps-safe:e2e-safe e2e-gaps-safe:head e2e-gaps-safe:e2e-gaps"
# the fourth round (README): the lane-query gap reading; every arm is named, none gated (sparse-query if it was run)
ROUND4="e2e-query scene-query sparse-query"
ROUND4_PAIRS="e2e-query:scene-query e2e-query:e2e-gaps e2e-query:e2e-motion e2e-query:head e2e-query:sparse-e2e e2e-query:pretrained scene-query:scene-gaps e2e-query:sparse-query"
# the fifth round (README): the lane query's gap net at its own constant step; every arm is named, none gated
ROUND5="e2e-query-step scene-query-step sparse-query-step"
ROUND5_PAIRS="e2e-query-step:scene-query-step e2e-query-step:e2e-query e2e-query-step:e2e-motion e2e-query-step:head e2e-query-step:sparse-e2e e2e-query-step:sb3-bc e2e-query-step:escape-rule e2e-query-step:pretrained scene-query-step:scene-query e2e-query-step:sparse-query-step"
# the sixth round (README): the lane-safety rule as a training target; both arms named, none gated
ROUND6="e2e-query-rule scene-query-rule"
ROUND6_PAIRS="e2e-query-rule:scene-query-rule e2e-query-rule:e2e-query-step e2e-query-rule:e2e-motion e2e-query-rule:head e2e-query-rule:sparse-e2e e2e-query-rule:sb3-bc e2e-query-rule:escape-rule e2e-query-rule:pretrained scene-query-rule:scene-query-step"
# the seventh round (README): the plan held to imitation, and the no-ELAI twin through e2e-query-rule; none gated
ROUND7="e2e-query-rule-bc sparse-query-rule"
ROUND7_PAIRS="e2e-query-rule-bc:e2e-query-rule e2e-query-rule-bc:head e2e-query-rule-bc:scene-query-rule e2e-query-rule-bc:sb3-bc e2e-query-rule-bc:escape-rule e2e-query-rule-bc:pretrained sparse-query-rule:e2e-query-rule sparse-query-rule:sparse-e2e"
# the eighth round (README): the anchor on the head's mean shift; one arm, not gated
ROUND8="e2e-query-rule-anchor"
ROUND8_PAIRS="e2e-query-rule-anchor:e2e-query-rule e2e-query-rule-anchor:head e2e-query-rule-anchor:scene-query-rule e2e-query-rule-anchor:sb3-bc e2e-query-rule-anchor:escape-rule e2e-query-rule-anchor:pretrained"
# the ninth round (README): the anchor at σ 0.6; one arm, not gated
ROUND9="e2e-query-rule-anchor-mid"
ROUND9_PAIRS="e2e-query-rule-anchor-mid:e2e-query-rule e2e-query-rule-anchor-mid:e2e-query-rule-anchor e2e-query-rule-anchor-mid:head e2e-query-rule-anchor-mid:scene-query-rule e2e-query-rule-anchor-mid:escape-rule e2e-query-rule-anchor-mid:pretrained"
ROUND10="e2e-query-rule-anchor-calm"
ROUND10_PAIRS="e2e-query-rule-anchor-calm:e2e-query-rule e2e-query-rule-anchor-calm:e2e-query-rule-anchor e2e-query-rule-anchor-calm:head e2e-query-rule-anchor-calm:scene-query-rule e2e-query-rule-anchor-calm:escape-rule e2e-query-rule-anchor-calm:pretrained"
ROUND11="e2e-query-rule-anchor-calm-late"
ROUND11_PAIRS="e2e-query-rule-anchor-calm-late:e2e-query-rule e2e-query-rule-anchor-calm-late:e2e-query-rule-anchor-calm e2e-query-rule-anchor-calm-late:head e2e-query-rule-anchor-calm-late:scene-query-rule e2e-query-rule-anchor-calm-late:escape-rule e2e-query-rule-anchor-calm-late:pretrained"
ROUND12="e2e-query-rule-hindsight"
ROUND12_PAIRS="e2e-query-rule-hindsight:e2e-query-rule e2e-query-rule-hindsight:head e2e-query-rule-hindsight:scene-query-rule e2e-query-rule-hindsight:sparse-query-rule e2e-query-rule-hindsight:escape-rule e2e-query-rule-hindsight:pretrained"
# the pairs of a round whose arm A has runs among FILES, and whose arm B has too where B is one of the round's own
# (here-strings, not `echo | grep -q`: under pipefail grep's early exit can kill echo and silently drop a pair)
present() {
  local round=$1 pairs=$2 files=$3 P A B
  for P in $pairs; do A=${P%%:*} B=${P##*:}; grep -q "test_$A-s[0-9]" <<< "$files" \
    && { [[ ! $round =~ (^| )$B( |$) ]] || grep -q "test_$B-s[0-9]" <<< "$files"; } && echo "$P"; done || true
}
for D in 1.0 0.5; do
  REF=docs/results/test_d$D.json.gz
  ALL=$(ls $R/test_*_d$D.json.gz | grep -v -E "test_($(echo $ROUND2 $ROUND3 $ROUND4 $ROUND5 $ROUND6 $ROUND7 $ROUND8 $ROUND9 $ROUND10 $ROUND11 $ROUND12 | sed 's/ /|/g'))-s[0-9]")  # rounds one, follow-ups
  FILES=$(echo "$ALL" | grep -v -E "$(echo $FOLLOWUPS | sed 's/ /|/g')")  # each run or group of runs
  FOLLOW=$ALL                                                             # ... and the follow-ups
  $PY experiments/e2e_finetune/seed_table.py $REF $FILES --recipes $REFS --paired $PAIRS \
    --title "Test block, difficulty $D: the study's recipes, every seed's last checkpoint" \
    --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $FILES)" --out $R/test_d$D.md > /dev/null
  $PY experiments/e2e_finetune/seed_table.py $REF $FOLLOW --recipes $REFS --paired $FOLLOWUP_PAIRS \
    --title "Test block, difficulty $D: the follow-up recipes beside the study's, every seed's last checkpoint" \
    --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $FOLLOW)" --out $R/test_followups_d$D.md > /dev/null
  SECOND=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND2 | sed 's/ /|/g'))-s[0-9]" || true)
  THIRD=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND3 | sed 's/ /|/g'))-s[0-9]" || true)
  FOURTH=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND4 | sed 's/ /|/g'))-s[0-9]" || true)
  FIFTH=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND5 | sed 's/ /|/g'))-s[0-9]" || true)
  SIXTH=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND6 | sed 's/ /|/g'))-s[0-9]" || true)
  SEVENTH=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND7 | sed 's/ /|/g'))-s[0-9]" || true)
  EIGHTH=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND8 | sed 's/ /|/g'))-s[0-9]" || true)
  NINTH=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND9 | sed 's/ /|/g'))-s[0-9]" || true)
  TENTH=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND10 | sed 's/ /|/g'))-s[0-9]" || true)
  ELEVENTH=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND11 | sed 's/ /|/g'))-s[0-9]" || true)
  TWELFTH=$(ls $R/test_*_d$D.json.gz | grep -E "test_($(echo $ROUND12 | sed 's/ /|/g'))-s[0-9]" || true)
  BOUNDS=$(ls docs/results/test_d${D}_bounds.json.gz 2>/dev/null || true)
  if [[ -n $TWELFTH ]]; then
    PRESENT12=$(present "$ROUND12" "$ROUND12_PAIRS" "$TWELFTH")
    $PY experiments/e2e_finetune/seed_table.py $REF $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH $NINTH $TENTH $ELEVENTH $TWELFTH \
      --recipes $REFS idm-planner lookahead-expert --paired $PRESENT12 \
      --title "Test block, difficulty $D: the twelfth round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH $NINTH $TENTH $ELEVENTH $TWELFTH)" --out $R/test_round12_d$D.md > /dev/null
  fi
  if [[ -n $ELEVENTH ]]; then
    PRESENT11=$(present "$ROUND11" "$ROUND11_PAIRS" "$ELEVENTH")
    $PY experiments/e2e_finetune/seed_table.py $REF $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH $NINTH $TENTH $ELEVENTH \
      --recipes $REFS idm-planner lookahead-expert --paired $PRESENT11 \
      --title "Test block, difficulty $D: the eleventh round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH $NINTH $TENTH $ELEVENTH)" --out $R/test_round11_d$D.md > /dev/null
  fi
  if [[ -n $TENTH ]]; then
    PRESENT10=$(present "$ROUND10" "$ROUND10_PAIRS" "$TENTH")
    $PY experiments/e2e_finetune/seed_table.py $REF $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH $NINTH $TENTH \
      --recipes $REFS idm-planner lookahead-expert --paired $PRESENT10 \
      --title "Test block, difficulty $D: the tenth round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH $NINTH $TENTH)" --out $R/test_round10_d$D.md > /dev/null
  fi
  if [[ -n $NINTH ]]; then
    PRESENT9=$(present "$ROUND9" "$ROUND9_PAIRS" "$NINTH")
    $PY experiments/e2e_finetune/seed_table.py $REF $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH $NINTH \
      --recipes $REFS idm-planner lookahead-expert --paired $PRESENT9 \
      --title "Test block, difficulty $D: the ninth round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH $NINTH)" --out $R/test_round9_d$D.md > /dev/null
  fi
  if [[ -n $EIGHTH ]]; then
    PRESENT8=$(present "$ROUND8" "$ROUND8_PAIRS" "$EIGHTH")
    $PY experiments/e2e_finetune/seed_table.py $REF $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH \
      --recipes $REFS idm-planner lookahead-expert --paired $PRESENT8 \
      --title "Test block, difficulty $D: the eighth round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH $EIGHTH)" --out $R/test_round8_d$D.md > /dev/null
  fi
  if [[ -n $SEVENTH ]]; then
    PRESENT7=$(present "$ROUND7" "$ROUND7_PAIRS" "$SEVENTH")
    $PY experiments/e2e_finetune/seed_table.py $REF $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH \
      --recipes $REFS idm-planner lookahead-expert --paired $PRESENT7 \
      --title "Test block, difficulty $D: the seventh round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH $SEVENTH)" --out $R/test_round7_d$D.md > /dev/null
  fi
  if [[ -n $SIXTH ]]; then
    # idm-planner and the privileged lookahead expert as reference rows too (at 1.0 the expert is in the bounds file)
    PRESENT6=$(present "$ROUND6" "$ROUND6_PAIRS" "$SIXTH")
    $PY experiments/e2e_finetune/seed_table.py $REF $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH \
      --recipes $REFS idm-planner lookahead-expert --paired $PRESENT6 \
      --title "Test block, difficulty $D: the sixth round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $BOUNDS $ALL $SECOND $THIRD $FOURTH $FIFTH $SIXTH)" --out $R/test_round6_d$D.md > /dev/null
  fi
  if [[ -n $FIFTH ]]; then
    PRESENT5=$(present "$ROUND5" "$ROUND5_PAIRS" "$FIFTH")
    $PY experiments/e2e_finetune/seed_table.py $REF $ALL $SECOND $THIRD $FOURTH $FIFTH --recipes $REFS --paired $PRESENT5 \
      --title "Test block, difficulty $D: the fifth round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $ALL $SECOND $THIRD $FOURTH $FIFTH)" --out $R/test_round5_d$D.md > /dev/null
  fi
  if [[ -n $FOURTH ]]; then
    PRESENT4=$(present "$ROUND4" "$ROUND4_PAIRS" "$FOURTH")
    $PY experiments/e2e_finetune/seed_table.py $REF $ALL $SECOND $THIRD $FOURTH --recipes $REFS --paired $PRESENT4 \
      --title "Test block, difficulty $D: the fourth round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $ALL $SECOND $THIRD $FOURTH)" --out $R/test_round4_d$D.md > /dev/null
  fi
  if [[ -n $THIRD ]]; then
    PRESENT3=$(for P in $ROUND3_PAIRS; do A=${P%%:*}; grep -q "test_$A-s[0-9]" <<< "$THIRD" && echo "$P"; done || true)
    $PY experiments/e2e_finetune/seed_table.py $REF $ALL $SECOND $THIRD --recipes $REFS --paired $PRESENT3 \
      --title "Test block, difficulty $D: the third round beside the earlier recipes, every seed's last checkpoint" \
      --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $ALL $SECOND $THIRD)" --out $R/test_round3_d$D.md > /dev/null
  fi
  [[ -z $SECOND ]] && continue
  PRESENT=$(for P in $ROUND2_PAIRS; do A=${P%%:*}; grep -q "test_$A-" <<< "$SECOND" && echo "$P"; done || true)
  $PY experiments/e2e_finetune/seed_table.py $REF $ALL $SECOND --recipes $REFS --paired $PRESENT \
    --title "Test block, difficulty $D: the second round beside the study's recipes, every seed's last checkpoint" \
    --commands "bash experiments/e2e_finetune/tables.sh  # inputs: $REF $(echo $ALL $SECOND)" --out $R/test_round2_d$D.md > /dev/null
done
