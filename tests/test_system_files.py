"""The shipped system files (issue 23): the committed SSD and OSP text is what `stewart system build`
writes now, every connection joins an output to an input of the same type and unit in the FMUs'
interface tables, every parameter value names a parameter of its FMU with the right type, and the
files read back to the values written."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import pytest

import stewart_core as sc
from fmu import controller_interface, plant_interface, pose_source_interface
from fmu import stewart_platform_interface as spi
from systems import build, osp, ssp
from systems.loop import COMPONENTS, connections, make_loop

TABLES = {"source": pose_source_interface.interface().variables, "inverse": spi.variables(),
          "controller": controller_interface.interface().variables, "plant": plant_interface.interface().variables}


def test_committed_files_are_the_generated_ones():
    for path, text in build.texts().items():
        assert path.is_file(), f"{path} is not committed: run `stewart system build`"
        assert path.read_text() == text, f"{path} differs from a fresh generation: run `stewart system build`"


def test_model_identifiers_are_the_tables():
    assert COMPONENTS == {"source": pose_source_interface.MODEL_IDENTIFIER, "inverse": spi.MODEL_IDENTIFIER,
                          "controller": controller_interface.MODEL_IDENTIFIER,
                          "plant": plant_interface.MODEL_IDENTIFIER}


def _vars(instance):
    return {v.name: v for v in TABLES[instance]}


def test_connections_join_outputs_to_inputs_of_one_type_and_unit():
    conns = connections()
    assert len(conns) == 54
    driven = set()
    for c in conns:
        out, inp = _vars(c.start).get(c.output), _vars(c.end).get(c.input)
        assert out is not None and out.causality == "output", c
        assert inp is not None and inp.causality == "input", c
        assert (out.type, out.unit) == (inp.type, inp.unit) == ("Real", inp.unit), c
        assert (c.end, c.input) not in driven, f"{c.end}.{c.input} driven twice"
        driven.add((c.end, c.input))
    # every input of the loop is driven, except the external wrench (zero: no payload force)
    for instance in COMPONENTS:
        free = {v.name for v in TABLES[instance] if v.causality == "input" and (instance, v.name) not in driven}
        assert free <= {f"{w}.{a}" for w in ("f_ext", "m_ext") for a in "xyz"}, (instance, free)


@pytest.mark.parametrize("trajectory", ["p2p", "sine"])
def test_parameters_name_parameters_of_their_fmu(trajectory):
    loop = make_loop(trajectory=trajectory)
    for instance, values in loop.parameters.items():
        table = _vars(instance)
        for name, value in values.items():
            assert name in table and table[name].causality == "parameter", (instance, name)
            assert table[name].type == ("Integer" if isinstance(value, int) else "Real"), (instance, name)
    # the platform parameters are every FMU parameter of the inverse FMU's table, on both sides
    platform = {s.name for s in sc.PARAM_SPECS}
    assert platform <= set(loop.parameters["inverse"]) and platform <= set(loop.parameters["plant"])


def test_files_read_back_to_the_values_written(tmp_path):
    loop = make_loop(trajectory="sine", options={"frequency": "1,1,1,1,1,1"}, kp=1.5e4, feedforward_gain=0.0,
                     step_s=2.5e-4, stop_s=1.25)
    (tmp_path / ssp.SSD_NAME).write_text(ssp.write_ssd(loop, "test"))
    (tmp_path / osp.FILE_NAME).write_text(osp.write_osp(loop))
    for reader in (ssp.read, osp.read):
        back, sources = reader(tmp_path)
        assert back == loop                       # every value bit for bit, its type, step and stop
        assert sorted(sources) == sorted(COMPONENTS)
    # the SSD is a valid SSP document as far as the engines parse it: namespaced elements
    root = ET.fromstring((tmp_path / ssp.SSD_NAME).read_text())
    assert root.tag == f"{{{ssp.NS['ssd']}}}SystemStructureDescription" and root.get("version") == "1.0"


def test_package_holds_the_ssd_and_every_fmu(tmp_path):
    fmus = {}
    for instance in COMPONENTS:
        fmus[instance] = tmp_path / f"{instance}.fmu"
        fmus[instance].write_bytes(instance.encode() * 3)
    text = ssp.write_ssd(make_loop(), "test")
    a = ssp.pack(text, fmus, tmp_path / "a.ssp")
    with zipfile.ZipFile(a) as zf:
        assert zf.read(ssp.SSD_NAME).decode() == text
        for instance, model in COMPONENTS.items():
            assert zf.read(f"resources/{model}.fmu") == instance.encode() * 3
    assert ssp.ssd_text(a) == text
    b = ssp.pack(text, fmus, tmp_path / "b.ssp")
    assert a.read_bytes() == b.read_bytes()      # reproducible: fixed entry times
