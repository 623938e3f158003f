"""Neighbouring tracks hung from shared supports: two catenaries as one linear system (seed 000).

At stations and on multi-track lines the catenaries of neighbouring tracks hang from common portals
or headspans, so a pantograph on one track excites the other track's wires through the support
structure. Here each inner support is one such structure (:class:`~pantogym.config.SharedSupports`):
a vertical DOF with a mass and a spring to the ground. Both tracks' steady arms are springs to it
instead of to the ground; a rigid messenger support sits on it (the messenger's DOF there *is* the
structure's), an elastic one is a spring to it. The two ends of the section are anchors, as in the
single-track model.

Each track is built as alone (its static state, FE and modal matrices are its single-track ones:
the structures are regulated so that both hang at their design heights [A]); coupling only adds the
structure DOFs and reroutes the support springs. With ``rigid`` supports nothing is coupled and the
system is the two single-track ones side by side.

Numbering: the composite DOFs are ordered by FE station, and at a station track 0's DOFs (in their
own order), then track 1's, then the structure's; the matrices stay banded (about twice a track's
half-bandwidth). The two tracks must share the FE stations (supports and droppers at the same
places: a :class:`~pantogym.config.ConfigError` names the difference), so that one station grid
carries both contact wires (the kernels' wire axis). The modal model composes the two tracks'
Craig-Bampton reductions the same way: boundary DOFs by station, then track 0's modes, then track 1's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.sparse

from ..config import ConfigError, MessengerSupport, NeighbourConfig, SharedSupports
from .fe import BandedAssembler
from .modal import ModalCatenary, build_modal_catenary
from .model import CatenaryModel, build_catenary_model

__all__ = ["CoupledCatenary", "CoupledModal", "couple_tracks", "couple_modal", "track_models"]

N_TRACKS = 2


def track_models(own: CatenaryModel, neighbour: NeighbourConfig) -> tuple[tuple[CatenaryModel, CatenaryModel], tuple[bool, bool]]:
    """The two tracks' FE models as the coupling needs them, and whether each one's messenger rests
    on the structures: ``own`` and the neighbour's catenary, each rebuilt with its messenger DOFs
    free at the supports where its messenger support is rigid and the structures move (the DOF
    merges with the structure's; the rebuild's 1 N/m support spring is taken out again by
    :func:`couple_tracks`). Checks that the tracks share stations and damping."""
    where = neighbour.source
    try:
        other = build_catenary_model(neighbour.catenary if neighbour.catenary is not None else own.config)
    except ConfigError as exc:
        raise ConfigError(f"{where}: catenary: {exc}") from exc
    if len(other.station_x_m) != len(own.station_x_m) or not np.allclose(other.station_x_m, own.station_x_m, rtol=0.0, atol=1e-9):
        raise ConfigError(
            f"{where}: catenary: the neighbouring track ({other.config.source}) must have its supports and droppers where the own "
            f"track's ({own.config.source}) are: their FE stations differ ({len(other.station_x_m)} against {len(own.station_x_m)})"
        )
    if other.config.damping != own.config.damping:
        raise ConfigError(
            f"{where}: catenary: the neighbouring track's damping {other.config.damping} must equal the own track's "
            f"{own.config.damping} (one Rayleigh damping for the coupled system)"
        )
    if other.contact_is_beam != own.contact_is_beam:
        raise ConfigError(f"{where}: catenary: both contact wires must have bending stiffness, or neither")
    models = [own, other]
    on_structure = [not neighbour.supports.rigid and m.config.messenger_support.rigid for m in models]
    for t, model in enumerate(models):
        if on_structure[t]:
            free = dataclasses.replace(model.config, messenger_support=MessengerSupport(rigid=False, stiffness_n_per_m=1.0))
            models[t] = build_catenary_model(free)
    return (models[0], models[1]), (on_structure[0], on_structure[1])


def _band_triplets(band: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, values) of the full symmetric matrix stored as a lower band."""
    k, j = np.nonzero(band)
    i = j + k
    inside = i < band.shape[1]
    i, j, k = i[inside], j[inside], k[inside]
    values = band[k, j]
    off = i != j
    return np.concatenate([i, j[off]]), np.concatenate([j, i[off]]), np.concatenate([values, values[off]])


def _to_band(rows: np.ndarray, cols: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    summed = scipy.sparse.coo_matrix((values, (rows, cols)), shape=(n, n)).tocsr().tocoo()  # duplicates summed
    lower = summed.row >= summed.col
    r, c, v = summed.row[lower], summed.col[lower], summed.data[lower]
    p = int(np.max(r - c)) if len(r) else 0
    assembler = BandedAssembler(n, p)
    band = assembler.band
    band[r - c, c] = v
    return band


def _fe_stations(model: CatenaryModel) -> np.ndarray:
    """FE station of each FE DOF of a track."""
    station = np.full(model.n_dofs, -1, dtype=np.int64)
    for dofs in (model.contact_dofs, model.messenger_dofs, model.stitch_dofs):
        for s in range(dofs.shape[0]):
            for d in dofs[s]:
                if d >= 0 and station[d] < 0:
                    station[d] = s
    return station


@dataclass(frozen=True)
class _Numbering:
    """Composite numbering of the tracks' DOFs and the structures'."""

    n: int
    track_dof: tuple[np.ndarray, ...]  # per track: composite index of each of its DOFs
    structure_dof: np.ndarray  # (n_s,): each support structure's composite DOF, -1 at the ends or when rigid


def _number(stations: list[np.ndarray], merged: list[np.ndarray], structure_stations: np.ndarray) -> _Numbering:
    """Order by (station, track, own index); ``merged[t]`` (n_s,) is the DOF of track t that is the
    structure's at each support (-1: none); ``structure_stations`` (n_s,) -1 where there is none."""
    keys = []
    for t, station in enumerate(stations):
        for d, s in enumerate(station):
            keys.append((int(s), t, d))
    for i, s in enumerate(structure_stations):
        if s >= 0:
            keys.append((int(s), N_TRACKS, i))
    keys.sort()
    track_dof = [np.full(len(station), -1, dtype=np.int64) for station in stations]
    structure_dof = np.full(len(structure_stations), -1, dtype=np.int64)
    merged_into = {(t, int(d)): i for t, m in enumerate(merged) for i, d in enumerate(m) if d >= 0}
    n = 0
    for _station, t, d in keys:
        if t == N_TRACKS:
            structure_dof[d] = n
        elif (t, d) in merged_into:
            continue
        else:
            track_dof[t][d] = n
        n += 1
    for (t, d), i in merged_into.items():
        track_dof[t][d] = structure_dof[i]
    return _Numbering(n, tuple(track_dof), structure_dof)


def _couplings(
    models: tuple[CatenaryModel, CatenaryModel],
    supports: SharedSupports,
    numbering: _Numbering,
    support_contact: list[np.ndarray],
    support_messenger: list[np.ndarray],
) -> tuple[list[tuple[int, int, float]], list[tuple[int, int, float]]]:
    """Stiffness and mass triplets the structures add (composite indices): their own spring and
    mass, and every support spring of the tracks moved from the ground to them."""
    stiffness: list[tuple[int, int, float]] = []
    mass: list[tuple[int, int, float]] = []
    for i, s_dof in enumerate(numbering.structure_dof):
        if s_dof < 0:
            continue
        stiffness.append((s_dof, s_dof, supports.stiffness_n_per_m))
        mass.append((s_dof, s_dof, supports.mass_kg))
        for t, model in enumerate(models):
            springs = [(support_contact[t][i], model.config.steady_arm.stiffness_n_per_m)]
            messenger = support_messenger[t][i]
            if numbering.track_dof[t][messenger] == s_dof:
                stiffness.append((s_dof, s_dof, -1.0))  # the rebuild's 1 N/m (track_models): the DOF rests on the structure
            else:
                springs.append((messenger, model.config.messenger_support.stiffness_n_per_m))
            for dof, k in springs:
                d = numbering.track_dof[t][dof]
                stiffness.extend([(d, s_dof, -k), (s_dof, d, -k), (s_dof, s_dof, k)])
    return stiffness, mass


def _compose(
    bands: list[tuple[np.ndarray, np.ndarray]], numbering: _Numbering, extra: tuple[list, list], n: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Composite (mass, stiffness) bands of the tracks' bands and the structures' triplets; ``n``
    the composite size (default: the numbering's)."""
    size = numbering.n if n is None else n
    out = []
    for which in (0, 1):  # mass, stiffness
        rows, cols, values = [], [], []
        for t, pair in enumerate(bands):
            r, c, v = _band_triplets(pair[which])
            rows.append(numbering.track_dof[t][r])
            cols.append(numbering.track_dof[t][c])
            values.append(v)
        if extra[1 - which]:
            r, c, v = np.array(extra[1 - which]).T
            rows.append(r.astype(np.int64))
            cols.append(c.astype(np.int64))
            values.append(v)
        out.append(_to_band(np.concatenate(rows), np.concatenate(cols), np.concatenate(values), size))
    p = max(b.shape[0] for b in out)
    mass_band, stiffness_band = (np.vstack([b, np.zeros((p - b.shape[0], size))]) for b in out)
    return mass_band, stiffness_band


@dataclass(frozen=True, eq=False)
class CoupledCatenary:
    """The FE model of two tracks on shared supports, with the arrays the kernel takes.

    Attributes (n composite DOFs, n_st stations shared by both tracks, n_s supports per track):
        tracks: the two tracks' FE models as coupled (see :func:`track_models`).
        supports: the shared support structures.
        track_dof: per track, the composite DOF of each of its FE DOFs.
        structure_dof: (n_s,) each support structure's DOF (-1 at the section's ends, or all when rigid).
        mass_band, stiffness_band: lower banded M and K, all droppers taut.
        contact_dofs: (2, n_st, 2) each contact wire's (w, theta) DOFs per station.
        dropper_contact_dof, dropper_messenger_dof, dropper_stiffness_n_per_m, dropper_tension_n:
            both tracks' droppers, track 0's first.
        support_contact_dof: (2 n_s,) the contact wire's DOF at each support, track 0's first.
        own_variant_dof: the DOF in ``tracks[0]`` of each DOF of the own track's model as given to
            :func:`couple_tracks` (they differ where that one holds its messenger fixed at the supports).
    """

    tracks: tuple[CatenaryModel, CatenaryModel]
    supports: SharedSupports
    track_dof: tuple[np.ndarray, np.ndarray]
    structure_dof: np.ndarray
    mass_band: np.ndarray
    stiffness_band: np.ndarray
    contact_dofs: np.ndarray
    dropper_contact_dof: np.ndarray
    dropper_messenger_dof: np.ndarray
    dropper_stiffness_n_per_m: np.ndarray
    dropper_tension_n: np.ndarray
    support_contact_dof: np.ndarray
    own_variant_dof: np.ndarray

    @property
    def n_dofs(self) -> int:
        return self.mass_band.shape[1]

    @property
    def own_dof(self) -> np.ndarray:
        """The composite DOF of each DOF of the own track's model as given (its loads' rows map through it)."""
        return self.track_dof[0][self.own_variant_dof]

    @property
    def station_x_m(self) -> np.ndarray:
        return self.tracks[0].station_x_m

    @property
    def contact_is_beam(self) -> bool:
        return self.tracks[0].contact_is_beam


def _support_dofs(model: CatenaryModel) -> tuple[np.ndarray, np.ndarray]:
    """Per support of a track: its contact-wire and messenger w DOFs (-1 at the ends)."""
    s_sup = np.searchsorted(model.station_x_m, model.support_x_m - 1e-9)
    contact = model.contact_dofs[s_sup, 0].copy()
    messenger = model.messenger_dofs[s_sup, 0].copy()
    contact[[0, -1]] = -1
    messenger[[0, -1]] = -1
    return contact, messenger


def _map(dof_map: np.ndarray, dofs: np.ndarray) -> np.ndarray:
    return np.where(dofs >= 0, dof_map[np.maximum(dofs, 0)], -1)


def _dof_map(source: CatenaryModel, target: CatenaryModel) -> np.ndarray:
    """The DOF in ``target`` of each DOF of ``source``, two builds of one line (by station and wire)."""
    out = np.full(source.n_dofs, -1, dtype=np.int64)
    for a, b in (
        (source.contact_dofs, target.contact_dofs),
        (source.messenger_dofs, target.messenger_dofs),
        (source.stitch_dofs, target.stitch_dofs),
    ):
        keep = a >= 0
        out[a[keep]] = b[keep]
    if np.any(out < 0):
        raise AssertionError("a DOF of the given model has none in its rebuild")
    return out


def couple_tracks(own: CatenaryModel, neighbour: NeighbourConfig) -> CoupledCatenary:
    """The FE model of the own track and the neighbouring one (``neighbour``) on shared supports."""
    models, on_structure = track_models(own, neighbour)
    supports = neighbour.supports
    stations = [_fe_stations(m) for m in models]
    support_contact, support_messenger = zip(*(_support_dofs(m) for m in models))
    s_sup = np.searchsorted(own.station_x_m, own.support_x_m - 1e-9)
    structure_stations = np.full(len(s_sup), -1, dtype=np.int64)
    if not supports.rigid:
        structure_stations[1:-1] = s_sup[1:-1]
    none = np.full(len(s_sup), -1)
    merged = [np.where(structure_stations >= 0, support_messenger[t], -1) if on_structure[t] else none for t in range(N_TRACKS)]
    numbering = _number(stations, merged, structure_stations)
    extra = _couplings(models, supports, numbering, list(support_contact), list(support_messenger))
    mass_band, stiffness_band = _compose([(m.mass_band, m.stiffness_band) for m in models], numbering, extra)
    td = numbering.track_dof
    return CoupledCatenary(
        tracks=models,
        supports=supports,
        track_dof=td,
        structure_dof=numbering.structure_dof,
        mass_band=mass_band,
        stiffness_band=stiffness_band,
        contact_dofs=np.stack([_map(td[t], m.contact_dofs) for t, m in enumerate(models)]),
        dropper_contact_dof=np.concatenate([td[t][m.dropper_contact_dof] for t, m in enumerate(models)]),
        dropper_messenger_dof=np.concatenate([td[t][m.dropper_messenger_dof] for t, m in enumerate(models)]),
        dropper_stiffness_n_per_m=np.concatenate([m.dropper_stiffness_n_per_m for m in models]),
        dropper_tension_n=np.concatenate([m.dropper_tension_n for m in models]),
        support_contact_dof=np.concatenate([_map(td[t], m.support_contact_dof) for t, m in enumerate(models)]),
        own_variant_dof=_dof_map(own, models[0]),
    )


def _boundary_fe_dofs(modal: ModalCatenary) -> np.ndarray:
    """The FE DOF of each boundary DOF of a reduction (its identity block comes first)."""
    n_b = modal.n_boundary
    cols = modal.reduction_cols[:n_b]
    if not np.array_equal(cols, np.arange(n_b)) or not np.all(modal.reduction_vals[:n_b] == 1.0):
        raise AssertionError("the reduction's triplets no longer start with the boundary identity block")
    return modal.reduction_rows[:n_b]


@dataclass(frozen=True, eq=False)
class CoupledModal(ModalCatenary):
    """The two tracks' Craig-Bampton reductions on shared supports, as the modal kernel takes them.

    A :class:`~pantogym.catenary.modal.ModalCatenary` (boundary DOFs first, then the modes: track
    0's, then track 1's) whose ``fe`` is the :class:`CoupledCatenary` (the reduction maps onto its
    DOFs: :meth:`to_full`, :meth:`project`), whose contact-wire element arrays carry a leading wire
    axis (one per track), and:

    Attributes:
        tracks: the two tracks' own reductions.
        boundary_dof: per track, the composite boundary index of each of its boundary DOFs.
        mode_offset: per track, the index of its first mode among the composite modes.
        structure_dof: (n_s,) each support structure's boundary DOF (-1: none).
    """

    tracks: tuple[ModalCatenary, ...] = ()
    boundary_dof: tuple[np.ndarray, ...] = ()
    mode_offset: tuple[int, ...] = ()
    structure_dof: np.ndarray | None = None

    def project_own(self, rows: np.ndarray, cols: np.ndarray, values: np.ndarray, n_cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`project` of FE loads on the own track given as triplets over the DOFs of its model
        as given to :func:`couple_tracks`."""
        return self.project(self.fe.own_dof[rows], cols, values, n_cols)


def couple_modal(coupled: CoupledCatenary, cutoff_hz: float | tuple[float, float] | None = None) -> CoupledModal:
    """The modal model of :func:`couple_tracks`'s system: each track reduced as alone (its
    config's cutoff unless ``cutoff_hz``), composed on the boundary DOFs with the structures."""
    modals = tuple(build_modal_catenary(m, cutoff_hz=cutoff_hz) for m in coupled.tracks)
    if modals[0].cutoff_hz != modals[1].cutoff_hz:
        raise ConfigError(
            f"the two tracks' modal cutoffs differ ({modals[0].cutoff_hz} against {modals[1].cutoff_hz} Hz): give cutoff_hz "
            "or the same mesh.modal_cutoff_hz to both catenary configs"
        )
    fe_station = [_fe_stations(m) for m in coupled.tracks]
    boundary_fe_dofs = [_boundary_fe_dofs(m) for m in modals]
    stations = [fe_station[t][boundary_fe_dofs[t]] for t in range(N_TRACKS)]
    # the same structures and merges as the FE model's, in boundary indices
    reduced_of_fe = []
    for t, modal in enumerate(modals):
        r = np.full(coupled.tracks[t].n_dofs, -1, dtype=np.int64)
        r[boundary_fe_dofs[t]] = np.arange(modal.n_boundary)
        reduced_of_fe.append(r)
    s_sup = np.searchsorted(coupled.station_x_m, coupled.tracks[0].support_x_m - 1e-9)
    structure_stations = np.where(coupled.structure_dof >= 0, s_sup, -1)
    support_contact, support_messenger = zip(*(_support_dofs(m) for m in coupled.tracks))
    merged = []
    for t in range(N_TRACKS):
        fe_messenger = support_messenger[t]
        is_merged = (structure_stations >= 0) & (fe_messenger >= 0)
        is_merged &= coupled.track_dof[t][np.maximum(fe_messenger, 0)] == coupled.structure_dof
        merged.append(np.where(is_merged, _map(reduced_of_fe[t], fe_messenger), -1))
    numbering = _number(stations, merged, structure_stations)
    n_b = numbering.n
    extra = _couplings(
        coupled.tracks,
        coupled.supports,
        numbering,
        [_map(reduced_of_fe[t], support_contact[t]) for t in range(N_TRACKS)],
        [_map(reduced_of_fe[t], support_messenger[t]) for t in range(N_TRACKS)],
    )
    mass_band, stiffness_band = _compose([(m.boundary_mass_band, m.boundary_stiffness_band) for m in modals], numbering, extra)
    bd = numbering.track_dof
    offsets = (0, modals[0].n_modes)

    def composite(t: int, reduced_index: np.ndarray) -> np.ndarray:
        """A track's reduced indices (boundary, then modes) as composite ones."""
        own_b = modals[t].n_boundary
        out = np.where(reduced_index >= own_b, n_b + offsets[t] + reduced_index - own_b, -1)
        boundary = (reduced_index >= 0) & (reduced_index < own_b)
        out[boundary] = bd[t][reduced_index[boundary]]
        return out

    k_max = max(m.element_mode_shape.shape[2] for m in modals)
    n_c = max(m.mode_coupling_dof.shape[1] for m in modals)

    def padded(a: np.ndarray, axis: int, size: int) -> np.ndarray:
        pad = [(0, 0)] * a.ndim
        pad[axis] = (0, size - a.shape[axis])
        return np.pad(a, pad)

    coupling_dof = np.concatenate(
        [padded(np.where(m.mode_coupling_dof >= 0, bd[t][np.maximum(m.mode_coupling_dof, 0)], -1), 1, n_c) for t, m in enumerate(modals)]
    )
    for t, m in enumerate(modals):
        if m.mode_coupling_dof.shape[1] < n_c:
            rows = slice(offsets[t], offsets[t] + m.n_modes)
            coupling_dof[rows, m.mode_coupling_dof.shape[1] :] = -1
    # the map to the coupled FE DOFs: the boundary identity first (a merged DOF once), then each
    # track's interior rows
    boundary_fe = np.full(n_b, -1, dtype=np.int64)
    for t in range(N_TRACKS):
        boundary_fe[bd[t]] = coupled.track_dof[t][boundary_fe_dofs[t]]
    structures = numbering.structure_dof >= 0
    boundary_fe[numbering.structure_dof[structures]] = coupled.structure_dof[structures]
    if np.any(boundary_fe < 0):
        raise AssertionError("a composite boundary DOF has no FE DOF")
    t_rows, t_cols, t_vals = [boundary_fe], [np.arange(n_b)], [np.ones(n_b)]
    for t, m in enumerate(modals):
        t_rows.append(coupled.track_dof[t][m.reduction_rows[m.n_boundary :]])
        t_cols.append(composite(t, m.reduction_cols[m.n_boundary :]))
        t_vals.append(m.reduction_vals[m.n_boundary :])
    return CoupledModal(
        fe=coupled,
        tracks=modals,
        boundary_dof=tuple(bd),
        mode_offset=offsets,
        cutoff_hz=modals[0].cutoff_hz,
        reduction_rows=np.concatenate(t_rows),
        reduction_cols=np.concatenate(t_cols),
        reduction_vals=np.concatenate(t_vals),
        boundary_mass_band=mass_band,
        boundary_stiffness_band=stiffness_band,
        mode_eigenvalue=np.concatenate([m.mode_eigenvalue for m in modals]),
        mode_coupling_dof=coupling_dof,
        mode_coupling_mass=np.concatenate([padded(m.mode_coupling_mass, 1, n_c) for m in modals]),
        element_segment=np.stack([m.element_segment for m in modals]),
        element_boundary_dof=np.stack([_map(bd[t], m.element_boundary_dof) for t, m in enumerate(modals)]),
        element_boundary_shape=np.stack([m.element_boundary_shape for m in modals]),
        element_mode_start=np.stack([n_b + offsets[t] + m.element_mode_start - m.n_boundary for t, m in enumerate(modals)]),
        element_mode_count=np.stack([m.element_mode_count for m in modals]),
        element_mode_shape=np.stack([padded(m.element_mode_shape, 2, k_max) for m in modals]),
        element_residual=np.stack([m.element_residual for m in modals]),
        dropper_contact_dof=np.concatenate([composite(t, m.dropper_contact_dof) for t, m in enumerate(modals)]),
        dropper_messenger_dof=np.concatenate([composite(t, m.dropper_messenger_dof) for t, m in enumerate(modals)]),
        support_contact_dof=np.concatenate([composite(t, m.support_contact_dof) for t, m in enumerate(modals)]),
        structure_dof=numbering.structure_dof,
    )
