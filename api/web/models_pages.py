"""Pages of models: versions with their metrics and lineage, aliases, download, a
version's firing on a recording, and two versions compared recording by recording."""

from __future__ import annotations

from fastapi import APIRouter, Request

from api import deps
from api.datasets import repository as datasets
from api.datasets.router import released
from api.errors import PayloadTooLarge, Unprocessable
from api.models import repository, service
from api.models.schemas import ALIAS

from .common import Web, WebForm, form_field, render, see_other

router = APIRouter(include_in_schema=False)


@router.get("/models")
def models_page(request: Request, web: Web, db: deps.DbSession):
    models = repository.models(db, web.workspace.id)
    versions = {m.name: service.version_views(db, m, repository.versions(db, m.id))
                for m in models}
    return render(request, "models.html", web, models=service.model_views(db, models),
                  versions=versions)


@router.get("/models/{name}")
def model_page(name: str, request: Request, web: Web, db: deps.DbSession):
    model = repository.model(db, web.workspace.id, name)
    views = service.version_views(db, model, repository.versions(db, model.id))
    return render(request, "model.html", web, model=service.model_views(db, [model])[0],
                  versions=views, datasets=datasets.datasets(db, web.workspace.id))


@router.post("/models/{name}/aliases")
def set_alias(name: str, request: Request, web: WebForm, db: deps.DbSession):
    import re

    alias = form_field(request, "alias")
    if not re.fullmatch(ALIAS, alias):
        raise Unprocessable("an alias is a letter then up to 99 letters, digits, '.', '_' or "
                            "'-'", field="alias")
    version = form_field(request, "version")
    if not (version.isascii() and version.isdigit()) or int(version[:11]) >= 2**31:
        raise Unprocessable("choose a version", field="version")
    service.set_alias(db, repository.model(db, web.workspace.id, name), alias, int(version))
    return see_other(f"/models/{name}")


@router.get("/recordings/{recording_id}/firing")
def firing(recording_id: str, model: str, version: str, web: Web, db: deps.DbSession,
           store: deps.Store):
    """Where a version fires on a stored recording, each detection a hit or a false
    alarm, and the events it missed (JSON for the recording page's overlay)."""
    found = repository.model(db, web.workspace.id, model)
    row = repository.version(db, found, version)
    recording = released(db, datasets.recording(db, web.workspace.id, recording_id))
    return service.detect_stored(store, found, row, recording)


def tally(out) -> dict[str, int]:
    """Hits, false alarms and misses of one replay; on a recording without events of the
    label every detection is a false alarm (SPEC §3)."""
    if out.stream:
        return {k: out.stream[k] for k in ("hits", "false_alarms", "misses")}
    return {"hits": 0, "false_alarms": len(out.detections), "misses": 0}


def _compared(request, db, store, web, name: str, versions: list[str], dataset_id: str):
    model = repository.model(db, web.workspace.id, name)
    rows = [repository.version(db, model, v) for v in versions]
    dataset = datasets.dataset(db, web.workspace.id, dataset_id)
    recordings = datasets.recordings(db, web.workspace.id, dataset.id)
    limit = request.app.state.settings.max_compare_recordings
    if len(recordings) > limit:
        raise PayloadTooLarge(f"the dataset has {len(recordings)} recordings; a comparison "
                              f"replays at most {limit} (TRANSIENT_MAX_COMPARE_RECORDINGS)",
                              field="dataset_id")
    db.commit()  # SQLite: no write lock held while the versions replay
    loaded = [service.load_version(store, r) for r in rows]
    table, totals = [], [{"hits": 0, "false_alarms": 0, "misses": 0} for _ in rows]
    for recording in recordings:
        outcomes = [service.detect_stored(store, model, r, recording, loaded=pair)
                    for r, pair in zip(rows, loaded, strict=True)]
        tallies = [tally(out) for out in outcomes]
        for total, counted in zip(totals, tallies, strict=True):
            for key in total:
                total[key] += counted[key]
        table.append((recording, tallies))
    return model, rows, dataset, table, totals


@router.get("/models/{name}/compare")
def compare(name: str, a: str, b: str, dataset_id: str, request: Request, web: Web,
            db: deps.DbSession, store: deps.Store):
    """Two versions replayed over one dataset: per recording, each one's hits, false
    alarms and misses, and the totals."""
    model, rows, dataset, table, totals = _compared(request, db, store, web, name, [a, b],
                                                    dataset_id)
    return render(request, "compare.html", web, model=model, rows=rows, dataset=dataset,
                  table=table, totals=totals)
