// File transfer between the page and the kernel (anywidget modules of the studio).
//
// Upload: a file input. The size is checked against the cap before a byte is sent (a file
// over it is announced, refused by the kernel with its one-line message, and never sent);
// then the file goes in chunks of `chunk_bytes` as binary buffers, which keeps every
// websocket message small whatever the file's size. The kernel checks everything again.
//
// Download: the kernel sends {type: "download", name, mime} with the file's bytes; the page
// saves them with an <a download> click and keeps the link visible for another click.
//
// Colours: the model's `colors` (rdkit_dance.views.theme.STUDIO) as --rd-studio-<name> CSS
// variables, which studio.css uses.

function setColors(el, colors) {
  for (const [name, value] of Object.entries(colors || {}))
    el.style.setProperty(`--rd-studio-${name}`, value);
}

function renderUpload({ model, el }) {
  el.classList.add("rd-upload");
  const input = document.createElement("input");
  input.type = "file";
  input.className = "rd-upload-input";
  input.accept = model.get("accept");
  const progress = document.createElement("span");
  progress.className = "rd-upload-progress";
  el.append(input, progress);
  model.on("change:accept", () => { input.accept = model.get("accept"); });
  // The page is on screen: the kernel may now start its slow work (loading the models).
  model.send({ type: "hello" });

  input.addEventListener("change", async () => {
    const file = input.files && input.files[0];
    if (!file) return;
    const cap = model.get("max_bytes");
    if (file.size > cap || file.size === 0) {
      model.send({ type: "refused", name: file.name, size: file.size });
      input.value = "";
      return;
    }
    model.send({ type: "begin", name: file.name, size: file.size });
    const step = model.get("chunk_bytes");
    try {
      for (let off = 0; off < file.size; off += step) {
        const buf = await file.slice(off, off + step).arrayBuffer();
        model.send({ type: "chunk", offset: off }, undefined, [buf]);
        progress.textContent = ` ${Math.round((100 * Math.min(file.size, off + step)) / file.size)} %`;
      }
      model.send({ type: "end" });
    } catch (err) {
      model.send({ type: "failed", name: file.name, reason: String(err) });
    }
    progress.textContent = "";
    input.value = "";
  });
}

function renderDownload({ model, el }) {
  el.classList.add("rd-download");
  const link = document.createElement("a");
  link.className = "rd-download-link";
  el.append(link);
  let url = null;
  model.on("msg:custom", (msg, buffers) => {
    if (!msg || msg.type !== "download" || !buffers || !buffers.length) return;
    if (url) URL.revokeObjectURL(url);
    const blob = new Blob([buffers[0]], { type: msg.mime || "application/octet-stream" });
    url = URL.createObjectURL(blob);
    link.href = url;
    link.download = msg.name;
    link.textContent = `${msg.name} (${Math.max(1, Math.round(blob.size / 1024))} kB)`;
    el.dataset.last = msg.name;
    el.dataset.count = String(Number(el.dataset.count || 0) + 1);
    link.click();
  });
}

export default {
  render({ model, el }) {
    setColors(el, model.get("colors"));
    model.on("change:colors", () => setColors(el, model.get("colors")));
    return model.get("kind") === "download" ? renderDownload({ model, el })
                                             : renderUpload({ model, el });
  },
};
