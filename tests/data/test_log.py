"""A plant log read from CSV: every cell checked, refusals naming the row and the column."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from fbr_core.data import log as log_module
from fbr_core.data import (
    ColumnMap,
    guess_columns,
    log_headers,
    log_inputs,
    parse_columns,
    read_log,
    read_log_bytes,
    read_log_file,
)
from fbr_core.errors import InputError
from fbr_core.inputs import Constant, PiecewiseLinear

COLUMNS = "t=time_h,F=flow_m3h,Sin=inlet_gCODl,S_out=outlet_gCODl,S@0.5=probe"
HEADER = "time_h,flow_m3h,inlet_gCODl,outlet_gCODl,probe"
GOOD = HEADER + "\n" + "\n".join([
    "10,0.002,5.0,0.31,",
    "11,0.003,5.1,0.30,1.2",
    "13,0.004,5.3,,1.1",
]) + "\n"


def read(text, columns=COLUMNS, **kw):
    return read_log(text, parse_columns(columns), **kw)


def refused(text, match, columns=COLUMNS, **kw):
    with pytest.raises(InputError, match=match) as info:
        read(text, columns, **kw)
    return info.value


# ---------------------------------------------------------------- a good log


def test_a_good_log_gives_relative_times_values_and_measurements():
    log = read(GOOD, source="bed.csv")
    assert_array_equal(log.t, [0.0, 1.0, 3.0])
    assert log.t0 == 10.0
    assert log.span == 3.0
    assert_allclose(log.F, [0.002, 0.003, 0.004])
    assert_allclose(log.Sin, [5.0, 5.1, 5.3])
    assert_allclose(log.measured["S_out"][0], [0.0, 1.0])
    assert_allclose(log.measured["S_out"][1], [0.31, 0.30])
    assert_allclose(log.measured["S@0.5"][0], [1.0, 3.0])
    assert_allclose(log.measured["S@0.5"][1], [1.2, 1.1])
    assert log.probe_depths() == {"S@0.5": 0.5}
    assert log.n_obs() == 4
    assert log.source == "bed.csv"
    assert log.columns == parse_columns(COLUMNS)


@pytest.mark.parametrize("unit, hours", [("min", 1 / 60), ("d", 24.0), ("h", 1.0)])
def test_time_units_are_converted_to_hours(unit, hours):
    log = read(GOOD, time_unit=unit)
    assert_allclose(log.t, np.array([0.0, 1.0, 3.0]) * hours)
    assert_allclose(log.t0, 10.0 * hours)
    assert_allclose(log.measured["S@0.5"][0], np.array([1.0, 3.0]) * hours)


def test_an_unknown_time_unit_is_refused():
    with pytest.raises(InputError, match=r"--time-unit='s' is not allowed: one of h, min, d"):
        read(GOOD, time_unit="s")


def test_the_log_arrays_cannot_be_changed():
    log = read(GOOD)
    with pytest.raises(ValueError):
        log.t[0] = 5.0


def test_a_log_without_inputs_mapped_has_none():
    log = read(GOOD, "t=time_h,S_out=outlet_gCODl")
    assert log.F is None and log.Sin is None
    assert list(log.measured) == ["S_out"]
    assert log.probe_depths() == {}


def test_only_a_time_column_needs_no_delimiter():
    log = read("t\n0\n2\n", "t=t")
    assert_array_equal(log.t, [0.0, 2.0])
    assert log.n_obs() == 0


# ---------------------------------------------------------------- text encoding and layout


def test_a_byte_order_mark_is_stripped_in_text_and_bytes():
    assert_allclose(read("\ufeff" + GOOD).t, [0.0, 1.0, 3.0])
    log = read_log_bytes(b"\xef\xbb\xbf" + GOOD.encode(), parse_columns(COLUMNS))
    assert_allclose(log.F, [0.002, 0.003, 0.004])


@pytest.mark.parametrize("end", ["\r\n", "\r"])
def test_windows_and_old_mac_line_ends_are_read(end):
    log = read(GOOD.replace("\n", end))
    assert_allclose(log.t, [0.0, 1.0, 3.0])
    assert_allclose(log.measured["S@0.5"][1], [1.2, 1.1])


def test_row_numbers_count_lines_with_carriage_return_line_ends():
    text = (HEADER + "\n0,1,5,0.3,\n1,1,abc,0.3,\n").replace("\n", "\r")
    refused(text, r"row 3.*column 'inlet_gCODl'")


def test_blank_lines_are_skipped_but_counted_as_lines():
    text = "\n" + HEADER + "\n0,1,5,0.3,\n   \n\n1,1,5,0.2,\n,,,,\n2,1,x,0.2,\n"
    refused(text, r"log row 8.*'inlet_gCODl' \(got 'x'\)")
    log = read(text.replace("x", "5"))
    assert_allclose(log.t, [0.0, 1.0, 2.0])


def test_semicolons_with_decimal_commas():
    text = "time_h;flow_m3h;inlet_gCODl;outlet_gCODl;probe\n0;1,5;5,25;0,3;\n0,5;2;5;0,25;1,75\n"
    log = read(text)
    assert_allclose(log.t, [0.0, 0.5])
    assert_allclose(log.F, [1.5, 2.0])
    assert_allclose(log.Sin, [5.25, 5.0])
    assert_allclose(log.measured["S_out"][1], [0.3, 0.25])
    assert_allclose(log.measured["S@0.5"][1], [1.75])


def test_tab_separated_with_decimal_commas():
    text = HEADER.replace(",", "\t") + "\n0\t1\t5\t0,3\t\n1\t1,25\t5\t0,2\t0,9\n"
    log = read(text)
    assert_allclose(log.F, [1.0, 1.25])
    assert_allclose(log.measured["S@0.5"][1], [0.9])


def test_a_decimal_comma_in_a_comma_file_is_refused_naming_the_row():
    text = HEADER + "\n0,1,5,0.3,\n1,1,5,1,5,\n"
    err = refused(text, r"log row 3.*5 fields like the header.*this row has 6.*decimal comma")
    assert err.key == "--data"


def test_a_short_row_is_refused():
    refused(HEADER + "\n0,1,5,0.3,\n1,1,5\n", r"row 3.*5 fields.*this row has 3\)")


def test_quoted_headers_and_fields():
    text = '"time, h";"flow";inlet\n"0";"1,5";5\n1;2;5\n'
    log = read_log(text, ColumnMap(t="time, h", F="flow", Sin="inlet"))
    assert_allclose(log.t, [0.0, 1.0])
    assert_allclose(log.F, [1.5, 2.0])
    assert log_headers(text) == ["time, h", "flow", "inlet"]


def test_quoted_comma_headers():
    text = '"time_h","flow_m3h"\n0,"1"\n1,2\n'
    assert_allclose(read(text, "t=time_h,F=flow_m3h").F, [1.0, 2.0])


def test_a_header_without_delimiter_is_refused_when_columns_are_needed():
    refused("time_h flow\n0 1\n1 1\n", r"row 1.*separated by ',', ';' or tab", "t=time_h flow,F=x")


def test_malformed_quotes_are_refused():
    refused(HEADER + '\n0,1,5,"0.3"x,\n', r"log row 2.*well-formed CSV")


def test_non_utf8_bytes_are_refused_naming_the_offset():
    raw = (HEADER + "\n0,1,5,0.3,\n").encode() + b"1,1,5,\xff,\n"
    offset = raw.index(b"\xff")
    with pytest.raises(InputError, match=rf"--data='bed.csv byte {offset}'.*0xff on line 3"):
        read_log_bytes(raw, parse_columns(COLUMNS), source="bed.csv")


def test_non_utf8_offset_counts_the_byte_order_mark():
    raw = b"\xef\xbb\xbf" + b"t\n\xfe\n1\n"
    with pytest.raises(InputError, match=r"byte 5'.*0xfe on line 2"):
        read_log_bytes(raw, parse_columns("t=t"))


# ---------------------------------------------------------------- cells


def test_text_in_a_number_names_the_row_and_the_column():
    text = HEADER + "\n0,1,5,0.3,\n1,abc,5,0.3,\n"
    err = refused(text, r"log row 3.*a finite number in column 'flow_m3h' \(got 'abc'\)")
    assert err.value == "log row 3"


@pytest.mark.parametrize("cell", ["nan", "inf", "-inf", "NaN", "Infinity"])
def test_nan_and_inf_are_refused(cell):
    refused(HEADER + f"\n0,1,5,0.3,\n1,1,5,{cell},\n",
            rf"row 3.*finite number in column 'outlet_gCODl' \(got '{cell}'\)")


def test_whitespace_around_numbers_is_fine():
    log = read(HEADER + "\n 0 , 1 ,5, 0.3 ,\n1,  2,5,0.2,  \n")
    assert_allclose(log.F, [1.0, 2.0])


@pytest.mark.parametrize("row, header, what", [
    ("1,-1,5,0.3,", "flow_m3h", "flow rate > 0"),
    ("1,0,5,0.3,", "flow_m3h", "flow rate > 0"),
    ("1,1,-5,0.3,", "inlet_gCODl", "concentration >= 0"),
    ("1,1,5,-0.3,", "outlet_gCODl", "concentration >= 0"),
    ("1,1,5,0.3,-1", "probe", "concentration >= 0"),
])
def test_negative_values_are_refused(row, header, what):
    refused(HEADER + "\n0,1,5,0.3,\n" + row + "\n", rf"row 3.*{what} in column '{header}'")


def test_zero_concentrations_are_fine():
    log = read(HEADER + "\n0,1,0,0,0\n1,1,0,0,0\n")
    assert_array_equal(log.Sin, [0.0, 0.0])


# ---------------------------------------------------------------- time


def test_a_duplicated_time_is_refused_naming_the_previous_time():
    refused(HEADER + "\n0,1,5,0.3,\n2.5,1,5,0.3,\n2.5,1,5,0.3,\n",
            r"row 4.*'time_h' after the previous row's 2.5 \(got 2.5\)")


def test_a_decreasing_time_is_refused():
    refused(HEADER + "\n0,1,5,0.3,\n3,1,5,0.3,\n2,1,5,0.3,\n", r"row 4.*previous row's 3 \(got 2\)")


def test_a_missing_time_is_refused():
    refused(HEADER + "\n0,1,5,0.3,\n,1,5,0.3,\n", r"row 3.*a time in column 'time_h' \(the cell is empty\)")


def test_negative_absolute_times_are_fine():
    log = read(HEADER + "\n-2,1,5,0.3,\n-1,1,5,0.3,\n")
    assert_array_equal(log.t, [0.0, 1.0])
    assert log.t0 == -2.0


# ---------------------------------------------------------------- headers


def test_a_mapped_header_missing_from_the_file_is_refused_listing_the_headers():
    refused(GOOD, r"row 1.*column 'flow' in the header \(the headers are 'time_h', 'flow_m3h'",
            "t=time_h,F=flow")


def test_a_mapped_header_twice_in_the_file_is_refused():
    refused("t,F,F\n0,1,1\n1,1,1\n", r"row 1.*column 'F' once in the header \(it is there 2 times\)", "t=t,F=F")


def test_log_headers_reads_the_header_row():
    assert log_headers("\ufeff" + GOOD) == HEADER.split(",")
    assert log_headers("a ; b;c\n1;2;3\n") == ["a", "b", "c"]
    assert log_headers("\n\nx\ty\n") == ["x", "y"]


# ---------------------------------------------------------------- input gaps and measured gaps


def test_an_interior_input_gap_is_bridged_in_time():
    log = read(HEADER + "\n0,1,4,,\n1,,,,\n4,2,10,,\n")
    assert_allclose(log.F, [1.0, 1.25, 2.0])
    assert_allclose(log.Sin, [4.0, 5.5, 10.0])


@pytest.mark.parametrize("text, row, header", [
    (HEADER + "\n0,,5,,\n1,1,5,,\n", 2, "flow_m3h"),
    (HEADER + "\n0,1,5,,\n1,1,5,,\n2,1,,,\n", 4, "inlet_gCODl"),
    (HEADER + "\n0,1,,,\n1,1,,,\n", 2, "inlet_gCODl"),
])
def test_a_leading_or_trailing_or_whole_input_gap_is_refused(text, row, header):
    refused(text, rf"log row {row}.*a value in column '{header}'")


def test_a_column_without_any_value_says_so():
    refused(HEADER + "\n0,1,,,\n1,1,,,\n", r"column 'inlet_gCODl' \(it has none\)")


def test_empty_measured_cells_are_skipped():
    log = read(HEADER + "\n0,1,5,,\n1,1,5,0.2,\n2,1,5,,0.7\n3,1,5,0.1,\n")
    assert_allclose(log.measured["S_out"][0], [1.0, 3.0])
    assert_allclose(log.measured["S_out"][1], [0.2, 0.1])
    assert_allclose(log.measured["S@0.5"][0], [2.0])
    assert log.n_obs() == 3


# ---------------------------------------------------------------- size limits


def test_too_few_rows_are_refused():
    refused(HEADER + "\n0,1,5,0.3,\n", r"at least 2 rows of data below the header \(got 1\)")
    refused(HEADER + "\n", r"got 0")
    refused("", r"the file is empty")


def test_too_many_rows_are_refused(monkeypatch):
    monkeypatch.setattr(log_module, "MAX_LOG_ROWS", 3)
    rows = "\n".join(f"{k},1,5,," for k in range(4))
    refused(HEADER + "\n" + rows, r"log row 5.*at most 3 rows")
    assert len(read(HEADER + "\n" + "\n".join(f"{k},1,5,," for k in range(3))).t) == 3


def test_a_too_big_file_is_refused(monkeypatch, tmp_path):
    monkeypatch.setattr(log_module, "MAX_LOG_BYTES", 20)
    with pytest.raises(InputError, match=r"--data='log' is not allowed: a file of at most 2e-05 MB"):
        read(GOOD)
    path = tmp_path / "big.csv"
    path.write_text(GOOD)
    with pytest.raises(InputError, match=r"--data='big.csv'.*at most 2e-05 MB"):
        read_log_file(str(path), parse_columns(COLUMNS))
    with pytest.raises(InputError, match=r"at most 2e-05 MB"):
        read_log_bytes(GOOD.encode(), parse_columns(COLUMNS))


def test_read_log_file_reads_and_names_the_file(tmp_path):
    path = tmp_path / "plant.csv"
    path.write_bytes(b"\xef\xbb\xbf" + GOOD.replace("\n", "\r\n").encode())
    log = read_log_file(str(path), parse_columns(COLUMNS), time_unit="min")
    assert log.source == "plant.csv"
    assert_allclose(log.t, [0.0, 1 / 60, 3 / 60])
    path.write_text(HEADER + "\n0,1,5,0.3,\n1,x,5,0.3,\n")
    with pytest.raises(InputError, match=r"plant.csv row 3.*'flow_m3h'"):
        read_log_file(str(path), parse_columns(COLUMNS))


def test_an_unreadable_file_is_refused(tmp_path):
    missing = str(tmp_path / "nope.csv")
    with pytest.raises(InputError, match=r"--data=.*nope.csv.*a readable file"):
        read_log_file(missing, parse_columns(COLUMNS))


# ---------------------------------------------------------------- column maps


def test_parse_columns_reads_every_name():
    cmap = parse_columns(" t = time_h , F=flow_m3h,Sin=inlet_gCODl,S_out=outlet_gCODl,S@0.5=probe,S@1=deep")
    assert cmap == ColumnMap(t="time_h", F="flow_m3h", Sin="inlet_gCODl",
                             measured=(("S_out", "outlet_gCODl"), ("S@0.5", "probe"), ("S@1", "deep")))


def test_parse_columns_without_measured_columns_is_fine():
    assert parse_columns("t=time") == ColumnMap(t="time")


@pytest.mark.parametrize("text", [COLUMNS, "t=a", "t=a,S@2.5=b,S_out=c", "Sin=x,t=y"])
def test_to_text_round_trips(text):
    cmap = parse_columns(text)
    assert parse_columns(cmap.to_text()) == cmap


def test_to_text_refuses_a_header_with_a_comma():
    with pytest.raises(InputError, match=r"a header without ','"):
        ColumnMap(t="time, h").to_text()


@pytest.mark.parametrize("text, match", [
    ("t=a,G=b", r"names t, F, Sin, S_out or S@z.*\(got 'G'\)"),
    ("t=a,S@-1=b", r"\(got 'S@-1'\)"),
    ("t=a,S@nan=b", r"\(got 'S@nan'\)"),
    ("t=a,S@x=b", r"\(got 'S@x'\)"),
    ("t=a,Fflow", r"missing '=' in 'Fflow'"),
    ("t=a,F=", r"a header after 'F=' \(it is empty\)"),
    ("t=a,F=b,F=c", r"each name once \('F' and 'F'"),
    ("t=a,S@0.5=b,S@.50=c", r"each name once \('S@0.5' and 'S@.50'"),
    ("t=a,F=a", r"each header once \('a' is given to both t and F\)"),
    ("F=a,Sin=b", r"a time column t=<header> \(none given\)"),
    ("", r"none given"),
    ("t=a,,F=b", r"one is empty"),
])
def test_parse_columns_refusals(text, match):
    with pytest.raises(InputError, match=match) as info:
        parse_columns(text)
    assert info.value.key == "--columns"
    assert info.value.value == text


def test_a_column_map_refuses_an_unknown_measured_name():
    with pytest.raises(InputError, match=r"columns='probe'.*S_out or S@z"):
        ColumnMap(t="t", measured=(("probe", "p"),))


def test_guess_columns_from_headers_with_units():
    cmap = guess_columns(["time_h", "F [m3/h]", "Sin", "S_out", "S@0.5", "notes"])
    assert cmap == ColumnMap(t="time_h", F="F [m3/h]", Sin="Sin", measured=(("S_out", "S_out"), ("S@0.5", "S@0.5")))


def test_guess_columns_with_words_and_suffixes():
    cmap = guess_columns(["Time (min)", "FLOW_m3h", "inlet_gCODl", "S_out_gCODl", "S@1.5 [g/l]", "Outlet"])
    assert cmap == ColumnMap(t="Time (min)", F="FLOW_m3h", Sin="inlet_gCODl",
                             measured=(("S_out", "S_out_gCODl"), ("S@1.5", "S@1.5 [g/l]")))


def test_guess_columns_refuses_headers_without_time():
    with pytest.raises(InputError, match=r"columns=\['flow', 'x'\].*a time column headed t or time"):
        guess_columns(["flow", "x"])


# ---------------------------------------------------------------- inputs


def digester_inlet(sin):
    return (sin,)


ROWS = HEADER + "\n0,1,4,,\n2,3,8,,\n3,2,6,,\n"


def test_log_inputs_linear_between_rows():
    inputs = log_inputs(read(ROWS), digester_inlet, F_default=9.0, Sin_default=9.0)
    assert isinstance(inputs.F, PiecewiseLinear)
    assert_allclose(inputs.F(np.array([0.0, 1.0, 2.0, 2.5, 3.0, 10.0])), [1.0, 2.0, 3.0, 2.5, 2.0, 2.0])
    assert_allclose(inputs.inlet[0](1.0), 6.0)
    assert_allclose(inputs.inlet_at(np.array([0.5, 2.5]))[:, 0], [5.0, 7.0])


def test_log_inputs_hold_keeps_each_rows_value_until_the_next():
    inputs = log_inputs(read(ROWS), digester_inlet, F_default=9.0, Sin_default=9.0, interp="hold")
    t = np.array([0.0, 1.0, 1.999, 2.0, 2.5, 3.0, 10.0])
    assert_allclose(inputs.F(t), [1.0, 1.0, 1.0, 3.0, 3.0, 2.0, 2.0])
    assert_allclose([inputs.F(float(x)) for x in t], [1.0, 1.0, 1.0, 3.0, 3.0, 2.0, 2.0])
    assert_allclose(inputs.inlet[0](t), [4.0, 4.0, 4.0, 8.0, 8.0, 6.0, 6.0])
    assert inputs.breakpoints(10.0) == [2.0, 3.0]


def test_log_inputs_use_the_defaults_for_unmapped_columns():
    log = read(ROWS, "t=time_h")
    inputs = log_inputs(log, digester_inlet, F_default=0.002, Sin_default=5.0, interp="hold")
    assert inputs.F == Constant(0.002)
    assert inputs.inlet == (Constant(5.0),)
    only_F = log_inputs(read(ROWS, "t=time_h,F=flow_m3h"), digester_inlet, 0.002, 5.0)
    assert_allclose(only_F.F(1.0), 2.0)
    assert only_F.inlet == (Constant(5.0),)


def test_log_inputs_pass_sin_through_the_inlet_of_the_preset():
    seen = []

    def two_components(sin):
        seen.append(sin)
        return (sin, Constant(0.0))

    inputs = log_inputs(read(ROWS), two_components, 1.0, 1.0)
    assert len(seen) == 1 and isinstance(seen[0], PiecewiseLinear)
    assert_allclose(inputs.inlet_at(2.0), [8.0, 0.0])


def test_log_inputs_refuse_an_unknown_interpolation():
    with pytest.raises(InputError, match=r"--interp='cubic' is not allowed: linear or hold"):
        log_inputs(read(ROWS), digester_inlet, 1.0, 1.0, interp="cubic")


def test_times_that_merge_once_converted_to_hours_are_refused():
    refused("t\n0\n5e-324\n", r"row 3.*times in column 't' that stay distinct in h", "t=t", time_unit="min")
