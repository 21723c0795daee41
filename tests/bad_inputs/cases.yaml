# The bad-input corpus: what PROACT does with each file (tests/test_bad_inputs.py).
#
#   file:     path(s) below tests/bad_inputs/ (a list imports several sources in one command)
#   run:      import     -> `proact data import FILE... --out TMP --pair p1 ARGS`
#             workspace  -> `proact workspace show FILE --json`
#             cohort     -> proact.sim.cohort.load_cohort(FILE)
#             study      -> proact.study.config.load_study_config(FILE)
#   args:     extra command-line arguments ({corpus} is this directory)
#   expect:   accepted (exit 0, no warning) | warned (exit 0, a one-line warning) |
#             rejected (exit 2 / ValueError, one error line, nothing written)
#   fragment: text the warning or error must contain
#   trials:   number of trials imported (accepted / warned)
#
# Files are written by make_corpus.py.

# --- generic CSV: controls and fixable mistakes
- {file: csv/good.csv, run: import, expect: accepted, trials: 1}
- {file: csv/semicolon.csv, run: import, expect: rejected, fragment: "pass --delimiter ';'"}
- {file: csv/semicolon.csv, run: import, args: [--delimiter, ";"], expect: accepted, trials: 1}
- {file: csv/tab.csv, run: import, expect: rejected, fragment: "pass --delimiter tab"}
- {file: csv/semicolon_renamed.csv, run: import, expect: rejected, fragment: "splits into 8 at ';': pass --delimiter ';' (and map the names with --columns"}
- file: csv/semicolon_renamed.csv
  run: import
  args: [--delimiter, ";", --columns, "t=time,x=px,y=py,z=pz"]
  expect: accepted
  trials: 1
- {file: csv/tab.csv, run: import, args: [--delimiter, tab], expect: accepted, trials: 1}
- {file: csv/time_ms.csv, run: import, expect: rejected, fragment: "looks like milliseconds: pass --time-unit ms"}
- {file: csv/time_ms.csv, run: import, args: [--time-unit, ms], expect: accepted, trials: 1}
- {file: csv/time_us.csv, run: import, expect: rejected, fragment: "pass --time-unit us"}
- {file: csv/time_is_frame_number.csv, run: import, expect: rejected, fragment: "the column counts frames (0, 1, 2, ...), it is not a time"}
- {file: csv/good.csv, run: import, args: [--time-unit, ms], expect: rejected, fragment: "pass --time-unit s"}
- {file: csv/renamed_columns.csv, run: import, expect: rejected, fragment: "missing column(s) ['t', 'x', 'y', 'z']"}
- file: csv/renamed_columns.csv
  run: import
  args: [--columns, "t=time,x=px,y=py,z=pz"]
  expect: accepted
  trials: 1
- {file: csv/millimetres.csv, run: import, expect: warned, fragment: "positions look like millimetres", trials: 1}
- {file: csv/millimetres.csv, run: import, args: [--units, m], expect: rejected, fragment: "positions look like millimetres, not metres"}
- {file: csv/millimetres.csv, run: import, args: [--units, mm], expect: accepted, trials: 1}
- {file: csv/gap.csv, run: import, expect: warned, fragment: "line 77: 1 gap(s) longer than 0.1 s", trials: 2}
- {file: csv/gap.csv, run: import, args: [--on-gap, reject], expect: rejected, fragment: "line 77, column 't': gap of 0.510 s"}
- {file: csv/quat_not_unit.csv, run: import, expect: warned, fragment: "line 42: 1 quaternion(s) not unit", trials: 1}
- {file: csv/vertical.csv, run: import, expect: warned, fragment: "is the up axis wrong", trials: 1}

# --- jumps (split out like gaps, or rejected) and sustained implausible motion (rejected)
- {file: csv/glitch_one_frame.csv, run: import, expect: warned, fragment: "line 62: position jump of 1.51 m in 0.01 s after line 61 (151 m/s", trials: 2}
- {file: csv/glitch_one_frame.csv, run: import, args: [--on-jump, reject], expect: rejected, fragment: "line 62, columns 'x'..'qw': position jump of 1.51 m"}
- {file: csv/marker_swap_offset.csv, run: import, expect: warned, fragment: "line 82: position jump of 0.801 m", trials: 2}
- {file: csv/orientation_flip.csv, run: import, expect: warned, fragment: "line 72: orientation jump of 170 deg", trials: 2}
- {file: csv/too_fast.csv, run: import, expect: rejected, fragment: "consecutive implausible steps"}
- {file: csv/interpolated_swap.csv, run: import, expect: rejected, fragment: "line 62 to line 82, columns 'x'..'z': acceleration 20 m/s^2"}

# --- broken content
- {file: csv/nan.csv, run: import, expect: rejected, fragment: "line 32, column 'y': value nan is not finite"}
- {file: csv/text_cell.csv, run: import, expect: rejected, fragment: "line 14, column 'x': 'n/a' is not a number"}
- {file: csv/missing_cell.csv, run: import, expect: rejected, fragment: "line 22, column 'qx': missing value"}
- {file: csv/decimal_comma.csv, run: import, args: [--delimiter, ";"], expect: rejected, fragment: "decimal commas are not read"}
- {file: csv/duplicate_time.csv, run: import, expect: rejected, fragment: "line 52, column 't': duplicate timestamp"}
- {file: csv/time_decreases.csv, run: import, expect: rejected, fragment: "line 52, column 't': timestamp decreases"}
- {file: csv/zero_quaternion.csv, run: import, expect: rejected, fragment: "line 35, columns 'qx'..'qw': quaternion norm 0"}
- {file: csv/duplicate_column.csv, run: import, expect: rejected, fragment: "column name(s) ['x'] appear more than once"}
- {file: csv/missing_column.csv, run: import, expect: rejected, fragment: "missing column(s) ['qw']"}
- {file: csv/empty.csv, run: import, expect: rejected, fragment: "empty file"}
- {file: csv/header_only.csv, run: import, expect: rejected, fragment: "no data rows after the header"}
- {file: csv/binary.csv, run: import, expect: rejected, fragment: "not a text CSV file"}
- {file: [csv/good.csv, csv/nan.csv], run: import, expect: rejected, fragment: "nan.csv: line 32"}

# --- OptiTrack Motive exports
- {file: motive/good_take.csv, run: import, expect: accepted, trials: 1}
- {file: motive/untracked_frames.csv, run: import, expect: warned, fragment: "line 58: rigid body 'box' untracked in 5 of 150 frames", trials: 1}
- {file: motive/glitch_take.csv, run: import, expect: warned, fragment: "line 98: position jump of 2.01 m", trials: 2}
- {file: motive/euler_take.csv, run: import, expect: rejected, fragment: "Rotation Type 'XYZ' is not supported"}

# --- user YAML/JSON files
- {file: config/workspace_dupkey.yaml, run: workspace, expect: rejected, fragment: "workspace_dupkey.yaml: workspace file: line 6: duplicate key 'start'"}
- {file: config/workspace_dupkey.json, run: workspace, expect: rejected, fragment: "workspace_dupkey.json: workspace file: duplicate key 'xmax'"}
- {file: config/workspace_syntax.yaml, run: workspace, expect: rejected, fragment: "workspace_syntax.yaml: line 3, column 1: not valid YAML/JSON"}
- {file: config/cohort_dupkey.yaml, run: cohort, expect: rejected, fragment: "cohort_dupkey.yaml: cohort file: line 4: duplicate key 'preferred_speed'"}
- {file: config/study_dupkey.yaml, run: study, expect: rejected, fragment: "study_dupkey.yaml: study config file: line 3: duplicate key 'users'"}
- {file: config/study_dupkey_nested.json, run: study, expect: rejected, fragment: "duplicate key 'users'"}
- {file: dataset_dupkey, run: import, expect: rejected, fragment: "dataset.json: duplicate key 'version'"}
- file: csv/good.csv
  run: import
  args: [--layout, dup, --workspace, "{corpus}/config/workspace_dupkey.yaml"]
  expect: rejected
  fragment: "workspace_dupkey.yaml: workspace file: line 6: duplicate key 'start'"
