# Runs `spikefly render|baseline|perceive` as a user does and checks what
# they print and write. OUT is a scratch directory.
function(run_ok out)
  execute_process(COMMAND ${SPIKEFLY} ${ARGN} OUTPUT_VARIABLE o ERROR_VARIABLE e RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "spikefly ${ARGN} failed (${rc}): ${e}")
  endif()
  set(${out} "${o}" PARENT_SCOPE)
endfunction()

function(run_bad field)
  execute_process(COMMAND ${SPIKEFLY} ${ARGN} OUTPUT_VARIABLE o ERROR_VARIABLE e RESULT_VARIABLE rc)
  if(NOT rc EQUAL 2)
    message(FATAL_ERROR "spikefly ${ARGN}: expected exit code 2, got ${rc}: ${e}")
  endif()
  string(FIND "${e}" "${field}: " at)
  if(at LESS 0)
    message(FATAL_ERROR "spikefly ${ARGN}: the error should name ${field}: ${e}")
  endif()
endfunction()

file(REMOVE_RECURSE ${OUT})

# render: PNG frames and events plus episode.json.
foreach(scenario ball window)
  run_ok(o render --scenario ${scenario} --seed 3 --out ${OUT}/${scenario})
  foreach(f episode.json frame_000.png events_001.png)
    if(NOT EXISTS ${OUT}/${scenario}/${f})
      message(FATAL_ERROR "render ${scenario}: ${f} missing")
    endif()
  endforeach()
  file(READ ${OUT}/${scenario}/episode.json ep)
  string(JSON n LENGTH "${ep}" trajectory)
  string(JSON nf LENGTH "${ep}" frames)
  string(JSON contacts TYPE "${ep}" contacts)
  if(n LESS 2 OR nf LESS 2 OR NOT contacts STREQUAL "ARRAY")
    message(FATAL_ERROR "render ${scenario}: thin episode.json (${n} samples, ${nf} frames)")
  endif()
endforeach()
file(READ ${OUT}/ball/episode.json ep)
string(JSON nf LENGTH "${ep}" frames)
if(nf LESS 20)
  message(FATAL_ERROR "render ball: a ~1 s episode at 31 fps has more than ${nf} frames")
endif()

# baseline: the oracle dodges, hover does not.
run_ok(o baseline ball --policy oracle --episodes 20 --seed 5)
string(JSON oracle GET "${o}" success_rate)
string(JSON episodes GET "${o}" episodes)
run_ok(o baseline ball --policy hover --episodes 20 --seed 5)
string(JSON hover GET "${o}" success_rate)
if(NOT episodes EQUAL 20 OR oracle LESS 0.95 OR NOT hover LESS 0.5)
  message(FATAL_ERROR "baseline: oracle ${oracle}, hover ${hover}, episodes ${episodes}")
endif()

# the camera-only heuristic, with its settings from --config.
run_ok(o baseline ball --policy camera --episodes 3 --seed 5 --config "{\"camera_policy\": {\"margin_m\": 0.2}}")
string(JSON policy GET "${o}" policy)
string(JSON score GET "${o}" score)
if(NOT policy STREQUAL "camera")
  message(FATAL_ERROR "baseline camera: ${o}")
endif()

# perceive: accuracy and detection over random placements.
run_ok(o perceive window --placements 100 --seed 2 --sensor-noise-std-gray 0 --sensor-texture-contrast 0
       --sensor-light-gradient-max-per-m 0 --perception-blur-sigma-px 0 --episode-window-side-spread-m 0
       --episode-distance-spread-m 0 --wall-window-side-m 1 --wall-distance-m 4 --episode-start-jitter-cells 0.3)
string(JSON accuracy GET "${o}" accuracy)
string(JSON detected GET "${o}" detected_rate)
if(accuracy LESS 0.99 OR detected LESS 0.99)
  message(FATAL_ERROR "perceive: accuracy ${accuracy}, detected_rate ${detected}")
endif()

# Bad input: exit code 2 and the field's name.
run_bad(policy baseline ball --policy teleport --episodes 3)
run_bad(camera_policy.margin_m baseline ball --policy camera --episodes 2 --config "{\"camera_policy\": {\"margin_m\": -1}}")
run_bad(episodes baseline ball --episodes 0)
run_bad(radius_m baseline ball --episodes 2 --ball-radius-m -1)
run_bad(scenario render --scenario moon --out ${OUT}/moon)
run_bad(placements perceive window --placements 0)
