// Transient web app: CSRF for scripts, confirmations, deletes and drag-and-drop uploads.
// No inline scripts anywhere (the CSP forbids them): pages mark elements with data-*.
"use strict";

const csrfToken = () => document.querySelector('meta[name="csrf-token"]').content;

function say(where, text, isError) {
  const node = where && where.querySelector ? where : document;
  const status = node.querySelector("[data-status]") || document.querySelector("[data-status]");
  if (!status) return;
  status.textContent = text;
  status.classList.toggle("error", !!isError);
}

async function api(method, url, body, headers) {
  // a same-origin request with the session cookie; unsafe methods carry the CSRF token
  const init = {method, credentials: "same-origin",
                headers: {"Accept": "application/json", "X-CSRF-Token": csrfToken(), ...(headers || {})}};
  if (body !== undefined) init.body = body;
  const response = await fetch(url, init);
  const type = response.headers.get("content-type") || "";
  const data = type.includes("json") ? await response.json() : null;
  if (!response.ok) {
    const where = data && (data.file || data.field) ? ` (${[data.file, data.row && "row " + data.row, data.column, data.field].filter(Boolean).join(", ")})` : "";
    throw new Error(((data && (data.detail || data.title)) || response.statusText) + where);
  }
  return data;
}

function groupOf(name) {
  // part03_rec2.csv → part03 (the folder format's convention); else the file's stem
  const stem = name.replace(/\.[^.]+$/, "");
  return stem.includes("_") ? stem.slice(0, stem.lastIndexOf("_")) : stem;
}

async function uploadFiles(zone, files) {
  const datasetId = zone.dataset.dataset;
  const groupInput = document.querySelector("[data-group]");
  let done = 0;
  try {
    if (zone.hasAttribute("data-create-from-zip")) {
      const file = files[0];
      const form = new FormData();
      const name = (document.getElementById("dataset-name").value || "").trim();
      form.append("name", name || file.name.replace(/\.zip$/i, ""));
      form.append("file", file, file.name);
      say(zone.parentNode, `Importing ${file.name}…`);
      const made = await api("POST", "/datasets/import", form);
      window.location.assign(made.href);
      return;
    }
    for (const file of files) {
      say(zone.parentNode, `Uploading ${file.name} (${done + 1} of ${files.length})…`);
      const form = new FormData();
      form.append("file", file, file.name);
      if (/\.zip$/i.test(file.name)) {
        await api("POST", `/v1/datasets/${datasetId}/import`, form);
      } else {
        form.append("group", (groupInput && groupInput.value.trim()) || groupOf(file.name));
        form.append("events", "[]");
        await api("POST", `/v1/datasets/${datasetId}/recordings`, form);
      }
      done += 1;
    }
    say(zone.parentNode, `Uploaded ${done} file(s).`);
    window.location.reload();
  } catch (err) {
    say(zone.parentNode, `Upload refused: ${err.message}. Nothing of this file was stored.`, true);
  }
}

function setupDropzone(zone) {
  const chooser = zone.querySelector("[data-file]");
  zone.addEventListener("dragover", (e) => { e.preventDefault(); zone.classList.add("over"); });
  zone.addEventListener("dragleave", () => zone.classList.remove("over"));
  zone.addEventListener("drop", (e) => {
    e.preventDefault();
    zone.classList.remove("over");
    if (e.dataTransfer.files.length) uploadFiles(zone, Array.from(e.dataTransfer.files));
  });
  zone.addEventListener("click", () => chooser.click());
  zone.addEventListener("keydown", (e) => {
    if (e.key === "Enter" || e.key === " ") { e.preventDefault(); chooser.click(); }
  });
  chooser.addEventListener("change", () => {
    if (chooser.files.length) uploadFiles(zone, Array.from(chooser.files));
  });
}

document.addEventListener("DOMContentLoaded", () => {
  document.querySelectorAll("[data-dropzone]").forEach(setupDropzone);
  document.querySelectorAll("form[data-confirm]").forEach((form) => {
    form.addEventListener("submit", (e) => { if (!window.confirm(form.dataset.confirm)) e.preventDefault(); });
  });
  document.querySelectorAll("button[data-delete]").forEach((button) => {
    button.addEventListener("click", async () => {
      if (!window.confirm(button.dataset.confirm)) return;
      try {
        await api("DELETE", button.dataset.delete);
        if (button.dataset.then) window.location.assign(button.dataset.then);
        else window.location.reload();
      } catch (err) { say(document, `Not deleted: ${err.message}`, true); }
    });
  });
  document.querySelectorAll("[data-select-on-focus]").forEach((input) => {
    input.addEventListener("focus", () => input.select());
  });
});

window.transient = {api, say, csrfToken};
