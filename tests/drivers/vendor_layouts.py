"""Device descriptions in two vendors' layouts, written by the project from the CiA 301/402 object lists.

No vendor's file is shipped: these stand in for them in the tests, with the quirks real files have
that the box must cope with (drivers/cobots/canopen/descriptions.py, axis.py):

- `positioning_controller`: an EDS laid out as a positioning controller's (maxon EPOS 70/10
  style): a DOMAIN object without a DataType (canopen cannot import it: the box reads a repaired
  copy and lists the repair), TPDOs without an event timer (sub-index 5), no 605Ah or 6066h,
  four RPDOs and four TPDOs whose default mappings differ in order from framewright-axis.eds, TPDO
  COB-IDs with bit 30 (no RTR) set, manufacturer objects in 2000h-5FFFh.
- `joint_module`: a DCF laid out as an arm joint module's (Pilz PRBT style): no 6084h, 6085h,
  605Ah, 6066h or 6099h (so no homing speeds: homing is not offered), two RPDOs, TPDOs 3 and 4
  disabled (COB-ID bit 31), [DeviceComissioning] node-id and baud rate, ParameterValue= on the
  commissioned entries, and no value for the device type or the vendor id.

Data types (CiA 301 table 44) and object codes (table 42) are named below, not imported from the box.
"""

from __future__ import annotations

import configparser
import io
from dataclasses import dataclass, field
from pathlib import Path

BOOLEAN, INT8, INT16, INT32, UINT8, UINT16, UINT32 = 0x1, 0x2, 0x3, 0x4, 0x5, 0x6, 0x7
DOMAIN, VAR, ARRAY, RECORD = 0x2, 0x7, 0x8, 0x9


@dataclass
class Entry:
    """One variable: a plain object or one sub-index of an array or record."""

    name: str
    data_type: int
    access: str = "rw"
    default: str | None = "0"
    pdo: bool = False
    value: str | None = None  # a DCF's ParameterValue


@dataclass
class Compound:
    """An ARRAY or RECORD: sub-index 0 (highest sub-index) is added from the members."""

    name: str
    members: dict[int, Entry]
    code: int = RECORD


@dataclass
class Domain:
    """A DOMAIN object as some vendors give it: no DataType, no AccessType."""

    name: str


Object = Entry | Compound | Domain


@dataclass
class Layout:
    objects: dict[int, Object]
    info: dict[str, str]
    commissioning: dict[str, str] = field(default_factory=dict)


def _mapping(index: int, sub: int, bits: int) -> str:
    return f"0x{index:04X}{sub:02X}{bits:02X}"


_BITS = {INT8: 8, UINT8: 8, INT16: 16, UINT16: 16, INT32: 32, UINT32: 32}


def _pdos(objects: dict[int, Object], kind: str, defaults: list[list[tuple[int, int]]],
          values: list[list[tuple[int, int]] | None], cob_ids: list[str], cob_values: list[str | None],
          comm_subs: tuple[int, ...], trans: list[str | None]) -> None:
    """Communication (1400h/1800h) and mapping (1600h/1A00h) parameters of len(defaults) PDOs."""
    comm_base, map_base = (0x1400, 0x1600) if kind == "rx" else (0x1800, 0x1A00)

    def width(index: int, sub: int) -> int:
        obj = objects[index]
        entry = obj.members[sub] if isinstance(obj, Compound) else obj
        assert isinstance(entry, Entry)
        return _BITS[entry.data_type]

    for n, default in enumerate(defaults):
        comm = {1: Entry("COB-ID", UINT32, default=cob_ids[n], value=cob_values[n]),
                2: Entry("Transmission type", UINT8, default="255", value=trans[n]),
                3: Entry("Inhibit time", UINT16), 5: Entry("Event timer", UINT16)}
        objects[comm_base + n] = Compound(f"{kind.upper()}PDO {n + 1} parameter",
                                          {s: comm[s] for s in comm_subs})
        given = values[n]
        members = {}
        for s in range(1, 9):
            d = _mapping(*default[s - 1], width(*default[s - 1])) if s <= len(default) else "0"
            v = None if given is None else (_mapping(*given[s - 1], width(*given[s - 1])) if s <= len(given) else "0")
            members[s] = Entry(f"Mapped object {s}", UINT32, default=d, value=v)
        objects[map_base + n] = Compound(f"{kind.upper()}PDO {n + 1} mapping", members)
        objects[map_base + n].members[0] = Entry("Number of mapped objects", UINT8, default=str(len(default)),
                                                 value=None if given is None else str(len(given)))


def _text(layout: Layout) -> str:
    ini = configparser.ConfigParser(interpolation=None)
    ini.optionxform = str  # type: ignore[assignment,method-assign]
    ini["FileInfo"] = {"FileName": layout.info["FileName"], "FileVersion": "1", "FileRevision": "0",
                       "EDSVersion": "4.0", "Description": layout.info["Description"],
                       "CreatedBy": "Framewright tests (tests/drivers/vendor_layouts.py)"}
    ini["DeviceInfo"] = {k: v for k, v in layout.info.items() if k not in ("FileName", "Description")}
    if layout.commissioning:
        ini["DeviceComissioning"] = layout.commissioning
    groups: dict[str, list[int]] = {"MandatoryObjects": [], "OptionalObjects": [], "ManufacturerObjects": []}
    for index in sorted(layout.objects):
        group = ("MandatoryObjects" if index in (0x1000, 0x1001, 0x1018) else
                 "ManufacturerObjects" if 0x2000 <= index <= 0x5FFF else "OptionalObjects")
        groups[group].append(index)
    for group, indices in groups.items():
        ini[group] = {"SupportedObjects": str(len(indices))} | {
            str(n): f"0x{index:04X}" for n, index in enumerate(indices, 1)}

    def put(section: str, entry: Entry) -> None:
        ini[section] = {"ParameterName": entry.name, "ObjectType": f"0x{VAR:X}",
                        "DataType": f"0x{entry.data_type:04X}", "AccessType": entry.access}
        if entry.default is not None:
            ini[section]["DefaultValue"] = entry.default
        ini[section]["PDOMapping"] = "1" if entry.pdo else "0"
        if entry.value is not None and layout.commissioning:
            ini[section]["ParameterValue"] = entry.value

    for index in sorted(layout.objects):
        obj, section = layout.objects[index], f"{index:04X}"
        if isinstance(obj, Domain):
            ini[section] = {"ParameterName": obj.name, "ObjectType": f"0x{DOMAIN:X}"}
        elif isinstance(obj, Entry):
            put(section, obj)
        else:
            members = {0: Entry("Highest sub-index supported", UINT8, "ro", str(max(obj.members)))} | obj.members
            ini[section] = {"ParameterName": obj.name, "ObjectType": f"0x{obj.code:X}",
                            "SubNumber": str(len(members))}
            for sub in sorted(members):
                put(f"{section}sub{sub:X}", members[sub])
    out = io.StringIO()
    ini.write(out, space_around_delimiters=False)
    return out.getvalue()


def _drive_objects(without: set[int]) -> dict[int, Object]:
    """The CiA 402 objects of a profile position servo drive (CiA 402-2), less `without`."""
    i32 = [(0x6062, "Position demand value", "ro"), (0x6063, "Position actual internal value", "ro"),
           (0x6064, "Position actual value", "ro"), (0x606C, "Velocity actual value", "ro"),
           (0x607A, "Target position", "rw"), (0x607C, "Home offset", "rw"), (0x60F4, "Following error actual value", "ro"),
           (0x60FF, "Target velocity", "rw")]
    u32 = [(0x6065, "Following error window"), (0x6067, "Position window"), (0x6081, "Profile velocity"),
           (0x6083, "Profile acceleration"), (0x6084, "Profile deceleration"), (0x6085, "Quick stop deceleration"),
           (0x609A, "Homing acceleration")]
    objects: dict[int, Object] = {
        0x6040: Entry("Controlword", UINT16, pdo=True), 0x6041: Entry("Statusword", UINT16, "ro", pdo=True),
        0x605A: Entry("Quick stop option code", INT16, default="2"),
        0x6060: Entry("Modes of operation", INT8, pdo=True), 0x6061: Entry("Modes of operation display", INT8, "ro", pdo=True),
        0x6066: Entry("Following error time out", UINT16, default="10"),
        0x6068: Entry("Position window time", UINT16),
        0x6077: Entry("Torque actual value", INT16, "ro", pdo=True),
        0x6098: Entry("Homing method", INT8, default="17"),
        0x607D: Compound("Software position limit", {1: Entry("Min position limit", INT32, default="-2147483648"),
                                                     2: Entry("Max position limit", INT32, default="2147483647")}, ARRAY),
        0x6099: Compound("Homing speeds", {1: Entry("Speed during search for switch", UINT32, default="100"),
                                           2: Entry("Speed during search for zero", UINT32, default="10")}, ARRAY),
        0x60C1: Compound("Interpolation data record", {1: Entry("Set-point", INT32, pdo=True)}, ARRAY),
        0x6502: Entry("Supported drive modes", UINT32, "ro", default="0x00000025"),
    }
    objects |= {i: Entry(n, INT32, a, pdo=True) for i, n, a in i32}
    objects |= {i: Entry(n, UINT32, default="1000", pdo=True) for i, n in u32}
    return {i: o for i, o in objects.items() if i not in without}


def _communication(vendor_id: str | None, product: str, device_type: str | None, consumers: int) -> dict[int, Object]:
    """The CiA 301 communication objects every drive has."""
    return {
        0x1000: Entry("Device type", UINT32, "ro", default=device_type),
        0x1001: Entry("Error register", UINT8, "ro"),
        0x1017: Entry("Producer heartbeat time", UINT16),
        0x1016: Compound("Consumer heartbeat time", {s: Entry(f"Consumer {s}", UINT32) for s in range(1, consumers + 1)},
                         ARRAY),
        0x1018: Compound("Identity", {1: Entry("Vendor-ID", UINT32, "ro", default=vendor_id),
                                      2: Entry("Product code", UINT32, "ro", default=product),
                                      3: Entry("Revision number", UINT32, "ro"),
                                      4: Entry("Serial number", UINT32, "ro")}),
    }


def positioning_controller() -> str:
    """EDS text in a positioning controller's layout (see the module's docstring)."""
    objects = _communication("0xFB", "0x70100000", "0x00020192", 2)  # 0xFB: maxon motor ag's CiA vendor id
    objects |= _drive_objects({0x605A, 0x6066, 0x60F4, 0x6077, 0x6063, 0x60C1})
    objects |= {0x2000: Entry("Node ID", UINT8, default="1"), 0x2001: Entry("CAN bit rate", UINT16),
                0x2100: Domain("Data recorder buffer"),
                0x2210: Compound("Sensor configuration", {1: Entry("Encoder pulses", UINT32, default="500"),
                                                          2: Entry("Sensor polarity", UINT16)})}
    _pdos(objects, "rx", [[(0x6060, 0), (0x6040, 0)], [(0x607A, 0), (0x6040, 0)], [(0x60FF, 0), (0x6040, 0)],
                          [(0x6083, 0), (0x6084, 0)]], [None] * 4,
          [f"$NODEID+0x{b:X}" for b in (0x200, 0x300, 0x400, 0x500)], [None] * 4, (1, 2), [None] * 4)
    _pdos(objects, "tx", [[(0x6064, 0), (0x6041, 0)], [(0x6061, 0), (0x6041, 0)], [(0x606C, 0), (0x6041, 0)],
                          [(0x6062, 0), (0x6041, 0)]], [None] * 4,
          [f"$NODEID+0x{0x40000000 + b:X}" for b in (0x180, 0x280, 0x380, 0x480)], [None] * 4, (1, 2, 3), [None] * 4)
    info = {"FileName": "positioning-controller.eds", "Description": "positioning controller layout",
            "VendorName": "project-written (positioning controller layout)", "VendorNumber": "0xFB",
            "ProductName": "positioning controller", "ProductNumber": "0x70100000", "BaudRate_1000": "1",
            "BaudRate_500": "1", "SimpleBootUpSlave": "1", "NrOfRXPDO": "4", "NrOfTXPDO": "4", "LSS_Supported": "0"}
    return _text(Layout(objects, info))


def joint_module(node_id: int = 12) -> str:
    """DCF text in an arm joint module's layout, commissioned at `node_id` (see the module's docstring)."""
    objects = _communication(None, "0x00000001", None, 3)
    objects |= _drive_objects({0x6084, 0x6085, 0x605A, 0x6066, 0x6099, 0x609A, 0x60FF})
    objects[0x1017] = Entry("Producer heartbeat time", UINT16, value="100")
    objects |= {0x2000: Entry("Motor temperature", INT16, "ro"), 0x2041: Entry("Brake state", UINT8, "ro"),
                0x2060: Compound("Commutation", {1: Entry("Pole pairs", UINT8, default="4"),
                                                 2: Entry("Offset", INT32)})}
    _pdos(objects, "rx", [[(0x6040, 0), (0x60C1, 1)], []], [[(0x6040, 0), (0x6060, 0), (0x60C1, 1)],
                                                           [(0x607A, 0), (0x6081, 0)]],
          ["$NODEID+0x200", "$NODEID+0x300"], [None, None], (1, 2), ["1", "1"])
    _pdos(objects, "tx", [[(0x6041, 0), (0x6077, 0), (0x6064, 0)], [(0x6063, 0), (0x6064, 0)], [], []],
          [[(0x6041, 0), (0x6061, 0)], None, None, None],
          [f"$NODEID+0x{b:X}" for b in (0x180, 0x280, 0x380, 0x480)],
          [None, None, "$NODEID+0x80000380", "$NODEID+0x80000480"], (1, 2, 5), ["1", None, None, None])
    info = {"FileName": "joint-module.dcf", "Description": "arm joint module layout",
            "VendorName": "project-written (joint module layout)", "ProductName": "joint module",
            "BaudRate_500": "1", "BaudRate_1000": "1", "SimpleBootUpSlave": "1", "NrOfRXPDO": "2",
            "NrOfTXPDO": "4", "LSS_Supported": "1"}
    return _text(Layout(objects, info, {"NodeID": str(node_id), "NodeName": f"joint_{node_id}",
                                        "Baudrate": "1000", "NetNumber": "1", "LSS_SerialNumber": "0"}))


def write(folder: Path) -> dict[str, Path]:
    """Both descriptions written into `folder`, by layout name."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"positioning-controller": folder / "positioning-controller.eds", "joint-module": folder / "joint-module.dcf"}
    paths["positioning-controller"].write_text(positioning_controller(), encoding="latin-1")
    paths["joint-module"].write_text(joint_module(), encoding="latin-1")
    return paths
