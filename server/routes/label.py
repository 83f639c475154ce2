"""The Label page's routes: frame folders (:mod:`server.labels`), their images, and one image's tip label
(saved at once to the folder's ``labels.coco.json``). Reads need any token; labelling needs operator."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import Response
from pydantic import BaseModel, Field

from server import labels as store
from server.auth import Operator, Viewer
from server.schemas import Finite, body_200, errors

router = APIRouter(tags=["label"])


class FolderSummary(BaseModel):
    """A frame folder: its name and counts of images, labelled images and those labelled "tip absent"."""

    name: str
    images: int
    labelled: int
    absent: int


class ImageLabel(BaseModel):
    """One image and its label: null (not labelled), "absent", or the tip [x, y] in COCO pixels
    (x right, y down, the image's top-left corner at 0, 0)."""

    file: str
    label: list[float] | Literal["absent"] | None


class FolderDetail(FolderSummary):
    image_list: list[ImageLabel]


class LabelBody(BaseModel):
    """The tip [x, y] in COCO pixels of the image (within its width × height), or "absent"."""

    label: Annotated[list[Finite], Field(min_length=2, max_length=2)] | Literal["absent"]


def _root(request: Request):
    s = request.app.state.settings
    return s.labels_dir if s.labels_dir is not None else s.runs_dir / "frames"


def _folder(request: Request, name: str):
    f = store.folder_path(_root(request), name)
    if f is None:
        raise HTTPException(404, f"folder {name[:128]!r} not found")
    return f


def _image(folder, name: str) -> tuple[int, int]:
    if name not in store.images(folder):
        raise HTTPException(404, f"image {name[:128]!r} not found in {folder.name!r}")
    size = store.image_size(folder, name)
    if size is None:
        raise HTTPException(404, f"image {name[:128]!r} is not a readable image")
    return size


@router.get("/label/folders", response_model=list[FolderSummary], responses=errors(401),
            summary="Frame folders to label (sub-folders of the labels directory holding images), with counts")
def list_folders(request: Request, _: Viewer) -> list[dict]:
    return store.list_folders(_root(request))


@router.get("/label/folders/{folder}", response_model=FolderDetail, responses=errors(401, 404),
            summary="A folder's images, sorted by name, each with its label")
def get_folder(folder: str, request: Request, _: Viewer) -> dict:
    return store.detail(_folder(request, folder))


@router.get("/label/folders/{folder}/images/{file}", response_class=Response,
            responses={**body_200("image/jpeg"), **errors(401, 404)}, summary="One image of a folder, as stored")
def get_image(folder: str, file: str, request: Request, _: Viewer) -> Response:
    opened = store.open_image(_folder(request, folder), file)
    if opened is None:
        raise HTTPException(404, f"image {file[:128]!r} not found")
    f, media = opened
    with f:
        return Response(f.read(), media_type=media, headers={"Cache-Control": "private, max-age=3600"})


@router.put("/label/folders/{folder}/images/{file}", response_model=FolderSummary,
            responses=errors(400, 401, 403, 404), summary="Label an image: the tip [x, y] (COCO px) or \"absent\"")
def put_label(folder: str, file: str, body: LabelBody, request: Request, _: Operator) -> dict:
    f = _folder(request, folder)
    w, h = _image(f, file)
    tip = None
    if body.label != "absent":
        x, y = body.label
        if not (0 <= x <= w and 0 <= y <= h):
            raise RequestValidationError([{"type": "value_error", "loc": ("body", "label"),  # FastAPI's 422 shape
                                           "msg": f"tip ({x:g}, {y:g}) is outside the {w}×{h} image"}])
        tip = (x, y)
    return store.set_label(f, file, tip, (w, h))


@router.delete("/label/folders/{folder}/images/{file}", response_model=FolderSummary,
               responses=errors(401, 403, 404), summary="Remove an image's label (back to not labelled)")
def delete_label(folder: str, file: str, request: Request, _: Operator) -> dict:
    f = _folder(request, folder)
    if file not in store.images(f):
        raise HTTPException(404, f"image {file[:128]!r} not found in {folder!r}")
    return store.clear_label(f, file)
