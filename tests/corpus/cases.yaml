# The malformed-file corpus: one bad file per case and the one-line error
# relnav must give for it. tests/test_corpus.py feeds each case to the
# command line as a user would and checks exit status 2, exactly one stderr
# line "relnav: WHERE:LINE: ..." (or "relnav: WHERE: ..." when `line` is
# null) containing `error`, no traceback and no Rust panic.
#
#   reader   how the case is fed (base/ is a small valid log):
#     log       `file` copied as LOG/`as` into a copy of base/; relnav run LOG
#               (`remove` instead deletes that file of the copy)
#     config    relnav run base --config `file`
#     estimate  relnav eval `file` --truth base
#     icra2018  relnav import icra2018 `file` --manifest icra2018/MANIFEST.yaml
#   where    the path the message names (default: `file`; log cases: log/`as`)
#   error    a substring of the message
#   line     the line it names (null: the problem is the whole file)
#
# Add a case: put the file in the folder of its reader, add an entry here.

# ---- relnav run: the log format (logio.read_log) ------------------------
- {name: uwb-truncated-file, reader: log, file: log/uwb-truncated-file.csv, as: uwb.csv, line: 8,
   error: "column 'range': missing value (the row has 3 of the 4 columns: cut short?)"}
- {name: uwb-truncated-row, reader: log, file: log/uwb-truncated-row.csv, as: uwb.csv, line: 5,
   error: "column 'responder': missing value (the row has 2 of the 4 columns"}
- {name: uwb-empty-field, reader: log, file: log/uwb-empty-field.csv, as: uwb.csv, line: 4,
   error: "column 'responder': missing value"}
- {name: uwb-wrong-column-order, reader: log, file: log/uwb-wrong-column-order.csv, as: uwb.csv,
   line: 1, error: "column 'requester' is column 3, expected column 2"}
- {name: uwb-missing-column, reader: log, file: log/uwb-missing-column.csv, as: uwb.csv, line: 1,
   error: "missing column 'responder' (the header must start with: t, requester, responder, range)"}
- {name: uwb-text-in-number, reader: log, file: log/uwb-text-in-number.csv, as: uwb.csv, line: 4,
   error: "column 'range': not a number: '2.8x2'"}
- {name: uwb-nan, reader: log, file: log/uwb-nan.csv, as: uwb.csv, line: 6,
   error: "column 'range': 'nan' is not finite"}
- {name: uwb-inf, reader: log, file: log/uwb-inf.csv, as: uwb.csv, line: 3,
   error: "column 'range': 'inf' is not finite"}
- {name: uwb-negative-range, reader: log, file: log/uwb-negative-range.csv, as: uwb.csv, line: 5,
   error: "negative range -1.772 m"}
- {name: uwb-absurd-range, reader: log, file: log/uwb-absurd-range.csv, as: uwb.csv, line: 7,
   error: "range 23750 m is beyond 1000 m"}
- {name: uwb-duplicate-measurement, reader: log, file: log/uwb-duplicate-measurement.csv,
   as: uwb.csv, line: 4,
   error: "requester 0 -> responder 1 at t = 10.05 s again (first on line 3): a duplicated row"}
- {name: uwb-backward-time, reader: log, file: log/uwb-backward-time.csv, as: uwb.csv, line: 6,
   error: "t = 10.12 s is before the previous row's t = 10.15 s"}
- {name: uwb-unknown-requester, reader: log, file: log/uwb-unknown-requester.csv, as: uwb.csv,
   line: 5, error: "unknown requester 2: rig.yaml has 2 requesters_b (indices 0..1)"}
- {name: uwb-unknown-responder, reader: log, file: log/uwb-unknown-responder.csv, as: uwb.csv,
   line: 3, error: "unknown responder 3: rig.yaml has 3 responders_t (indices 0..2)"}
- {name: uwb-negative-index, reader: log, file: log/uwb-negative-index.csv, as: uwb.csv, line: 4,
   error: "unknown responder -1"}
- {name: uwb-non-integer-index, reader: log, file: log/uwb-non-integer-index.csv, as: uwb.csv,
   line: 6, error: "requester 0.5 is not an antenna index (an integer)"}
- {name: uwb-empty, reader: log, file: log/uwb-empty.csv, as: uwb.csv, line: 1,
   error: "empty file (expected a header row)"}
- {name: uwb-header-only, reader: log, file: log/uwb-header-only.csv, as: uwb.csv, line: 2,
   error: "no data rows (the file has only its header)"}
- {name: uwb-not-utf8, reader: log, file: log/uwb-not-utf8.csv, as: uwb.csv, line: 6,
   error: "not UTF-8 text (byte 0xff at column 18"}
- {name: uwb-binary, reader: log, file: log/uwb-binary.csv, as: uwb.csv, line: 2,
   error: "not UTF-8 text"}
- {name: uwb-missing, reader: log, file: null, remove: uwb.csv, where: log/uwb.csv, line: null,
   error: "file not found (every log needs uwb.csv or tdoa.csv)"}
- {name: baro-duplicate-time, reader: log, file: log/baro-duplicate-time.csv, as: baro.csv,
   line: 4, error: "t = 10.1 s is not after the previous row's t = 10.1 s (time must strictly increase)"}
- {name: baro-backward-time, reader: log, file: log/baro-backward-time.csv, as: baro.csv, line: 4,
   error: "t = 10.05 s is not after the previous row's t = 10.1 s"}
- {name: attitude-zero-quaternion, reader: log, file: log/attitude-zero-quaternion.csv,
   as: attitude.csv, line: 3, error: "quaternion (qw, qx, qy, qz) is zero"}
- {name: truth-inf, reader: log, file: log/truth-inf.csv, as: truth.csv, line: 3,
   error: "column 'py': '-inf' is not finite"}
- {name: rangefinder-missing-column, reader: log, file: log/rangefinder-missing-column.csv,
   as: rangefinder.csv, line: 1, error: "missing column 'range'"}

- {name: uwb-nul-padding, reader: log, file: log/uwb-nul-padding.csv, as: uwb.csv, line: 62,
   error: "the line holds 20000 NUL bytes, not numbers"}
- {name: uwb-long-digits, reader: log, file: log/uwb-long-digits.csv, as: uwb.csv, line: 4,
   error: "(60000 characters) is not finite (reads as inf)"}
- {name: truth-beyond-bound, reader: log, file: log/truth-beyond-bound.csv, as: truth.csv,
   line: 5, error: "column 'px': 1e+308 is beyond the physical bound of +-100000 m"}

# ---- relnav run: the log's rig.yaml (config.load_rig) -------------------
- {name: rig-responders-not-a-list, reader: log, file: rig/responders-not-a-list.yaml,
   as: rig.yaml, line: 4,
   error: "responders_t: expected a non-empty list of [x, y, z] in metres, got 7"}
- {name: rig-vector-of-two, reader: log, file: rig/vector-of-two.yaml, as: rig.yaml, line: 3,
   error: "requesters_b[1]: expected a 3-vector [x, y, z], got a list of 2"}
- {name: rig-text-in-number, reader: log, file: rig/text-in-number.yaml, as: rig.yaml, line: 9,
   error: "noise.uwb_range: expected a number, got 'three centimetres' (text)"}
- {name: rig-boolean-as-number, reader: log, file: rig/boolean-as-number.yaml, as: rig.yaml,
   line: 8, error: "target_height: expected a number, got true (a boolean)"}
- {name: rig-nan, reader: log, file: rig/nan.yaml, as: rig.yaml, line: 8,
   error: "target_height: expected a finite number, got nan"}
- {name: rig-negative-noise, reader: log, file: rig/negative-noise.yaml, as: rig.yaml, line: 9,
   error: "noise.uwb_range: must be > 0, got -0.03"}
- {name: rig-unknown-key, reader: log, file: rig/unknown-key.yaml, as: rig.yaml, line: 8,
   error: "responder_t: unknown key (known here: requesters_b, responders_t"}
- {name: rig-unknown-nested-key, reader: log, file: rig/unknown-nested-key.yaml, as: rig.yaml,
   line: 10, error: "filter.gate.uwbb: unknown key"}
- {name: rig-mapping-expected, reader: log, file: rig/mapping-expected.yaml, as: rig.yaml, line: 8,
   error: "noise: expected a mapping of keys, got 0.03"}
- {name: rig-wrong-choice, reader: log, file: rig/wrong-choice.yaml, as: rig.yaml, line: 8,
   error: "motion_model: expected inertial or kinematic, got 'ballistic'"}
- {name: rig-range-offsets-shape, reader: log, file: rig/range-offsets-shape.yaml, as: rig.yaml,
   line: 8, error: "range_offsets: expected 2 rows (requesters_b) of 3 numbers (responders_t)"}
- {name: rig-missing-responders, reader: log, file: rig/missing-responders.yaml, as: rig.yaml,
   line: null, error: "responders_t: missing"}
- {name: rig-repeated-key, reader: log, file: rig/repeated-key.yaml, as: rig.yaml, line: 8,
   error: "requesters_b: key repeated (first on line 1)"}
- {name: rig-syntax-error, reader: log, file: rig/syntax-error.yaml, as: rig.yaml, line: 3,
   error: "invalid YAML: expected ',' or ']'"}
- {name: rig-tab-indent, reader: log, file: rig/tab-indent.yaml, as: rig.yaml, line: 6,
   error: "invalid YAML: found character '\\t' that cannot start any token"}
- {name: rig-top-level-list, reader: log, file: rig/top-level-list.yaml, as: rig.yaml, line: 1,
   error: "expected a mapping of keys at the top level, got a list of 2"}
- {name: rig-empty, reader: log, file: rig/empty.yaml, as: rig.yaml, line: null,
   error: "requesters_b: missing (the file has no keys: it is empty, or only comments)"}
- {name: rig-not-utf8, reader: log, file: rig/not-utf8.yaml, as: rig.yaml, line: 8,
   error: "not UTF-8 text (byte 0xe9"}
- {name: rig-missing, reader: log, file: null, remove: rig.yaml, where: log/rig.yaml, line: null,
   error: "file not found"}

- {name: rig-billion-laughs, reader: log, file: rig/billion-laughs.yaml, as: rig.yaml,
   line: 17, error: "invalid YAML: more than 64 aliases (*name): refused"}
- {name: rig-deep-nesting, reader: log, file: rig/deep-nesting.yaml, as: rig.yaml, line: 8,
   error: "invalid YAML: nested more than 32 levels deep: refused"}
- {name: rig-duplicate-antenna, reader: log, file: rig/duplicate-antenna.yaml, as: rig.yaml,
   line: 7, error: "responders_t[2]: the same antenna as [0] ([2, 0, 0.5])"}

# ---- relnav run --config FILE (config.engine_config) --------------------
- {name: config-wrong-type, reader: config, file: config/wrong-type.yaml, line: 2,
   error: "filter.lag: expected a number, got 'fast' (text)"}
- {name: config-list-for-number, reader: config, file: config/list-for-number.yaml, line: 2,
   error: "noise.uwb_range: expected a number, got a list of 1"}
- {name: config-unknown-key, reader: config, file: config/unknown-key.yaml, line: 3,
   error: "filter.output_rat: unknown key (known here: lag, output_rate"}
- {name: config-gate-out-of-range, reader: config, file: config/gate-out-of-range.yaml, line: 3,
   error: "filter.gate.uwb: must be <= 1, got 1.5"}
- {name: config-inertial-without-imu, reader: config, file: config/inertial-without-imu.yaml,
   line: 1, error: "motion_model: inertial needs raw IMU data but the log has no imu.csv"}
- {name: config-syntax-error, reader: config, file: config/syntax-error.yaml, line: 3,
   error: "invalid YAML"}
- {name: config-not-a-mapping, reader: config, file: config/not-a-mapping.yaml, line: 1,
   error: "expected a mapping of keys at the top level, got 'just some text' (text)"}
- {name: config-empty, reader: config, file: config/empty.yaml, line: null,
   error: "no keys in the file (empty, or only comments): an override changes nothing"}
- {name: config-comments-only, reader: config, file: config/comments-only.yaml, line: null,
   error: "no keys in the file (empty, or only comments)"}
- {name: config-missing, reader: config, file: config/no-such-file.yaml, line: null,
   error: "file not found"}

- {name: config-float-any-form, reader: config, file: config/float-any-form.yaml, line: 5,
   error: "filter.lag: expected a finite number, got inf"}
- {name: config-output-rate-too-high, reader: config, file: config/output-rate-too-high.yaml,
   line: 2, error: "filter.output_rate: must be <= 1000, got 1e+06"}

# ---- relnav eval EST.csv (logio.read_estimate) --------------------------
- {name: estimate-truncated-file, reader: estimate, file: estimate/truncated-file.csv, line: 8,
   error: "column 'pz': missing value (the row has 3 of the 17 columns: cut short?)"}
- {name: estimate-truncated-row, reader: estimate, file: estimate/truncated-row.csv, line: 4,
   error: "column 'vz': missing value (the row has 6 of the 17 columns"}
- {name: estimate-missing-column, reader: estimate, file: estimate/missing-column.csv, line: 1,
   error: "missing column 'pz'"}
- {name: estimate-wrong-column-order, reader: estimate, file: estimate/wrong-column-order.csv,
   line: 1, error: "column 'px' is column 3, expected column 2"}
- {name: estimate-text-in-number, reader: estimate, file: estimate/text-in-number.csv, line: 5,
   error: "column 'px': not a number: 'O.51'"}
- {name: estimate-nan, reader: estimate, file: estimate/nan.csv, line: 3,
   error: "column 'px': 'NaN' is not finite"}
- {name: estimate-inf, reader: estimate, file: estimate/inf.csv, line: 6,
   error: "column 'px': '1e999' is not finite (reads as inf)"}
- {name: estimate-backward-time, reader: estimate, file: estimate/backward-time.csv, line: 5,
   error: "t = 10.15 s is not after the previous row's t = 10.2 s"}
- {name: estimate-duplicate-time, reader: estimate, file: estimate/duplicate-time.csv, line: 4,
   error: "t = 10.1 s is not after the previous row's t = 10.1 s"}
- {name: estimate-zero-quaternion, reader: estimate, file: estimate/zero-quaternion.csv, line: 7,
   error: "quaternion (qw, qx, qy, qz) is zero"}
- {name: estimate-empty, reader: estimate, file: estimate/empty.csv, line: 1,
   error: "empty file (expected a header row)"}
- {name: estimate-header-only, reader: estimate, file: estimate/header-only.csv, line: 2,
   error: "no data rows"}

# ---- relnav import icra2018 (importers/icra2018.read_table, convert) ----
- {name: icra2018-wrong-column-count, reader: icra2018, file: icra2018/wrong-column-count.csv,
   line: 6, error: "27 fields, expected 28"}
- {name: icra2018-wrong-column-count-first-row, reader: icra2018,
   file: icra2018/wrong-column-count-first-row.csv, line: 1,
   error: "27 fields; expected 28 (with a header) or 38"}
- {name: icra2018-wrong-header, reader: icra2018, file: icra2018/wrong-header.csv, line: 1,
   error: "header is not the dataset's 28-column one"}
- {name: icra2018-truncated-file, reader: icra2018, file: icra2018/truncated-file.csv, line: 14,
   error: "5 fields, expected 28"}
- {name: icra2018-text-in-number, reader: icra2018, file: icra2018/text-in-number.csv, line: 8,
   error: "column 25: not a number: '3.2m'"}
- {name: icra2018-empty-field, reader: icra2018, file: icra2018/empty-field.csv, line: 7,
   error: "column 27: not a number: ''"}
- {name: icra2018-nan, reader: icra2018, file: icra2018/nan.csv, line: 5,
   error: "column 25: 'nan' is not finite"}
- {name: icra2018-inf, reader: icra2018, file: icra2018/inf.csv, line: 9,
   error: "column 20: 'inf' is not finite"}
- {name: icra2018-backward-time, reader: icra2018, file: icra2018/backward-time.csv, line: 10,
   error: "is before the previous row's t"}
- {name: icra2018-bad-antenna-id, reader: icra2018, file: icra2018/bad-antenna-id.csv, line: 4,
   error: "uwbAntId = 5: expected 0, 1, 16 or 17"}
- {name: icra2018-non-integer-antenna-id, reader: icra2018,
   file: icra2018/non-integer-antenna-id.csv, line: 12,
   error: "uwbAntId = 0.5: expected 0, 1, 16 or 17"}
- {name: icra2018-bad-responder-id, reader: icra2018, file: icra2018/bad-responder-id.csv,
   line: 11, error: "uwbRspdrId = 4: the rig has 2 responders"}
- {name: icra2018-bad-radio-id, reader: icra2018, file: icra2018/bad-radio-id.csv, line: 3,
   error: "uwbRqstrId = 7: expected 2 or 3"}
- {name: icra2018-non-positive-range, reader: icra2018, file: icra2018/non-positive-range.csv,
   line: 7, error: "uwbD = -3.25: a range must be > 0 m"}
- {name: icra2018-absurd-range, reader: icra2018, file: icra2018/absurd-range.csv, line: 6,
   error: "uwbD = 65535: a range must be <= 1000 m"}
- {name: icra2018-not-utf8, reader: icra2018, file: icra2018/not-utf8.csv, line: 5,
   error: "not UTF-8 text (byte 0xb0"}
- {name: icra2018-empty, reader: icra2018, file: icra2018/empty.csv, line: null,
   error: "no data rows"}
- {name: icra2018-header-only, reader: icra2018, file: icra2018/header-only.csv, line: null,
   error: "no data rows"}
