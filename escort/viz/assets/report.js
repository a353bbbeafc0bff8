// escort run report: the 3-D replay (three.js, bundled in the page as the global THREE).
//
// Reads the JSON in #escort-meta and the deflated, byte-shuffled float32 arrays in
// #escort-frames (see escort/viz/replay.py), builds the scene once and then only moves
// capsules, obstacles, frames and closest-point lines from frame to frame. It renders on
// demand: while playing, or when the view or the time slider changes.
// World frame: z up, metres. Exposes window.escortReplay for tests and for the console.
(function () {
  "use strict";

  // The series colours come with the data (meta.colors: escort.viz.palette, the figures'
  // own); these are the scene's neutral colours.
  const COLORS = {
    obstacle: 0x8c8c8c,
    background: 0xf5f7fa,
    grid: 0xb0b8c0,
    gridMinor: 0xd8dde2,
    label: "#3d4652",
  };
  const SPEEDS = [0.1, 0.25, 0.5, 1, 2, 4];

  function fail(message, error) {
    const status = document.getElementById("viewer-status");
    if (status) {
      status.textContent = message;
      status.hidden = false;
    }
    document.body.dataset.replay = "failed";
    if (error) console.error(message, error);
  }

  function base64Bytes(text) {
    const bin = atob(text.replace(/\s+/g, ""));
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  async function inflate(bytes) {
    if (typeof DecompressionStream === "undefined") {
      throw new Error("this browser cannot inflate the replay data (no DecompressionStream)");
    }
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }

  function unshuffle(bytes) {
    const n = bytes.length / 4;
    const out = new Uint8Array(bytes.length);
    for (let b = 0; b < 4; b++) {
      const src = b * n;
      for (let i = 0; i < n; i++) out[4 * i + b] = bytes[src + i];
    }
    return out.buffer;
  }

  function arrays(meta, buffer) {
    const out = {};
    for (const [name, a] of Object.entries(meta.arrays)) {
      const Type = a.dtype === "u32" ? Uint32Array : Float32Array;
      out[name] = new Type(buffer, a.offset, a.length);
    }
    return out;
  }

  // ---------------------------------------------------------------- colours by distance
  // Contact vermillion, amber halfway, bluish green at rho0 and beyond: the stops of
  // escort.viz.palette.DISTANCE_STOPS (meta.distance_stops), as the figures have them.
  function distanceStops(meta) {
    return meta.distance_stops.map(([x, hex]) => {
      const c = new THREE.Color(hex);
      return [x, [c.r, c.g, c.b]];
    });
  }
  function distanceColor(stops, d, rho0, color) {
    const x = Math.min(Math.max(d / rho0, 0), 1);
    for (let i = 1; i < stops.length; i++) {
      if (x <= stops[i][0]) {
        const [x0, c0] = stops[i - 1];
        const [x1, c1] = stops[i];
        const s = (x - x0) / (x1 - x0);
        color.setRGB(c0[0] + s * (c1[0] - c0[0]), c0[1] + s * (c1[1] - c0[1]),
          c0[2] + s * (c1[2] - c0[2]));
        return color;
      }
    }
    const last = stops[stops.length - 1][1];
    return color.setRGB(last[0], last[1], last[2]);
  }

  // ---------------------------------------------------------------- text in the scene
  // A text label as a sprite (a canvas texture, nothing fetched) of the given world height.
  function textSprite(text, height, color, bold) {
    const px = 48;
    const canvas = document.createElement("canvas");
    const ctx = canvas.getContext("2d");
    const font = (bold ? "bold " : "") + px + "px system-ui, 'DejaVu Sans', sans-serif";
    ctx.font = font;
    const w = Math.ceil(ctx.measureText(text).width) + 8;
    canvas.width = w;
    canvas.height = px + 12;
    ctx.font = font;
    ctx.textBaseline = "middle";
    ctx.textAlign = "center";
    ctx.fillStyle = color;
    ctx.fillText(text, w / 2, canvas.height / 2);
    const texture = new THREE.CanvasTexture(canvas);
    texture.colorSpace = THREE.SRGBColorSpace;
    const material = new THREE.SpriteMaterial({ map: texture, depthTest: false, transparent: true });
    const sprite = new THREE.Sprite(material);
    sprite.scale.set((height * w) / canvas.height, height, 1);
    sprite.renderOrder = 10;
    return sprite;
  }

  // The floor grid's metre marks and axis names, and the world axes' letters.
  function axisLabels(grid, gridSize, radius, planar) {
    const group = new THREE.Group();
    const h = Math.max(radius * 0.05, 0.05);
    const half = gridSize / 2;
    const x0 = grid.position.x - half;
    const y0 = grid.position.y - half;
    const z = grid.position.z;
    const pad = h * 1.2;
    for (let m = Math.ceil(x0); m <= x0 + gridSize + 1e-9; m++) {
      const label = textSprite(m + "", h, COLORS.label, false);
      label.position.set(m, y0 - pad, z);
      group.add(label);
    }
    for (let m = Math.ceil(y0); m <= y0 + gridSize + 1e-9; m++) {
      const label = textSprite(m + "", h, COLORS.label, false);
      label.position.set(x0 - pad, m, z);
      group.add(label);
    }
    const xName = textSprite("x [m]", h * 1.15, COLORS.label, true);
    xName.position.set(grid.position.x, y0 - 3 * pad, z);
    const yName = textSprite("y [m]", h * 1.15, COLORS.label, true);
    yName.position.set(x0 - 3 * pad, grid.position.y, z);
    group.add(xName, yName);
    const axes = [["x", [1, 0, 0], "#c62828"], ["y", [0, 1, 0], "#2e7d32"], ["z", [0, 0, 1], "#1565c0"]];
    for (const [name, dir, color] of axes) {
      if (planar && name === "z") continue;
      const label = textSprite(name, h * 1.3, color, true);
      label.position.set(dir[0] * 0.38, dir[1] * 0.38, dir[2] * 0.38);
      group.add(label);
    }
    return group;
  }

  // ------------------------------------------------------------------------ the scene
  function build(meta, A) {
    const container = document.getElementById("viewer");
    const canvasHolder = document.getElementById("viewer-canvas");
    const F = meta.frames;
    const lo = new THREE.Vector3(...meta.bounds[0]);
    const hi = new THREE.Vector3(...meta.bounds[1]);
    const center = lo.clone().add(hi).multiplyScalar(0.5);
    const radius = Math.max(hi.clone().sub(lo).length() / 2, 0.5);

    const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    canvasHolder.appendChild(renderer.domElement);
    const scene = new THREE.Scene();
    scene.background = new THREE.Color(COLORS.background);
    const camera = new THREE.PerspectiveCamera(40, 1, radius / 200, radius * 40);
    const controls = new THREE.OrbitControls(camera, renderer.domElement);
    controls.enableDamping = false;

    scene.add(new THREE.HemisphereLight(0xffffff, 0x8090a0, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 2.0);
    sun.position.set(center.x + 3 * radius, center.y - 4 * radius, center.z + 6 * radius);
    scene.add(sun);

    // floor grid (z = 0, or under a planar scene; 0.25 m squares) with its metre marks, and
    // the world axes with their letters
    const gridSize = Math.ceil(radius * 3);
    const grid = new THREE.GridHelper(gridSize, gridSize * 4, COLORS.grid, COLORS.gridMinor);
    grid.rotation.x = Math.PI / 2;
    grid.position.set(Math.round(center.x), Math.round(center.y), meta.planar ? -0.07 : 0);
    scene.add(grid);
    scene.add(triad(0.3, 1.0));
    const labels = axisLabels(grid, gridSize, radius, meta.planar);
    scene.add(labels);
    const stops = distanceStops(meta);

    const Y = new THREE.Vector3(0, 1, 0);
    const Z = new THREE.Vector3(0, 0, 1);
    const tmpA = new THREE.Vector3();
    const tmpB = new THREE.Vector3();
    const tmpD = new THREE.Vector3();

    // robots: one CapsuleGeometry per link (rigid: fixed length), moved every frame
    const robots = {};
    for (const [role, info] of Object.entries(meta.robots)) {
      const mat = new THREE.MeshStandardMaterial({
        color: meta.colors[role] || 0x888888,
        roughness: 0.55,
        metalness: 0.1,
        transparent: role === "leader",
        opacity: role === "leader" ? 0.85 : 1.0,
      });
      const group = new THREE.Group();
      group.name = role;
      const meshes = info.radii.map((r, k) => {
        const m = new THREE.Mesh(
          new THREE.CapsuleGeometry(r, Math.max(info.lengths[k], 1e-4), 6, 18), mat);
        group.add(m);
        return m;
      });
      scene.add(group);
      robots[role] = { group, meshes, data: A[role + "_capsules"], K: info.radii.length };
    }

    function placeSegment(mesh, data, base, scaleLength) {
      tmpA.set(data[base], data[base + 1], data[base + 2]);
      tmpB.set(data[base + 3], data[base + 4], data[base + 5]);
      mesh.position.copy(tmpA).add(tmpB).multiplyScalar(0.5);
      tmpD.copy(tmpB).sub(tmpA);
      const len = tmpD.length();
      if (len > 1e-9) mesh.quaternion.setFromUnitVectors(Y, tmpD.multiplyScalar(1 / len));
      if (scaleLength) mesh.scale.set(1, Math.max(len, 1e-6), 1);
      return len;
    }

    // obstacles, each in its own colour (its clearance curve's in the figures)
    const obstacles = [];
    for (const [j, o] of meta.obstacles.entries()) {
      const color = o.color || COLORS.obstacle;
      const solid = new THREE.MeshStandardMaterial({
        color, roughness: 0.8, transparent: true, opacity: 0.6,
      });
      const planeMat = new THREE.MeshStandardMaterial({
        color, roughness: 0.9, transparent: true, opacity: 0.12,
        side: THREE.DoubleSide, depthWrite: false,
      });
      const edgeMat = new THREE.LineBasicMaterial({ color, transparent: true, opacity: 0.75 });
      const group = new THREE.Group();
      group.name = o.name;
      for (const item of o.items) {
        const obj = renderItem(item, A, solid, planeMat, edgeMat, center, radius, meta.planar);
        if (obj) group.add(obj);
      }
      setPose(group, o.pose, 0);
      scene.add(group);
      obstacles.push({ group, data: o.moving ? A["obstacle" + j + "_pose"] : null });
    }

    // reference and follower frames, the reference marker, the tool paths
    const frameSize = Math.max(radius * 0.08, 0.08);
    const refFrame = triad(frameSize, 0.55);
    const folFrame = triad(frameSize * 1.25, 1.0);
    const refMarker = new THREE.Mesh(new THREE.SphereGeometry(frameSize * 0.12, 16, 12),
      new THREE.MeshBasicMaterial({ color: meta.colors.reference }));
    const frames = new THREE.Group();
    frames.add(refFrame, folFrame, refMarker);
    scene.add(frames);

    const paths = new THREE.Group();
    const pathLines = {};
    for (const role of ["reference", "follower"]) {
      const pose = A[role + "_pose"];
      if (!pose) continue;
      const pts = new Float32Array(F * 3);
      for (let i = 0; i < F; i++) {
        pts[3 * i] = pose[7 * i];
        pts[3 * i + 1] = pose[7 * i + 1];
        pts[3 * i + 2] = pose[7 * i + 2];
      }
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.BufferAttribute(pts, 3));
      // the reference dashed, as in the figures
      const material = role === "reference"
        ? new THREE.LineDashedMaterial({
          color: meta.colors.reference, transparent: true, opacity: 0.7,
          dashSize: frameSize * 0.35, gapSize: frameSize * 0.25,
        })
        : new THREE.LineBasicMaterial({ color: meta.colors.follower, transparent: true, opacity: 0.9 });
      const line = new THREE.Line(g, material);
      if (role === "reference") line.computeLineDistances();
      pathLines[role] = line;
      paths.add(line);
    }
    scene.add(paths);

    // closest-point lines: thin cylinders coloured by distance
    const lineGroup = new THREE.Group();
    const lineMeshes = [];
    const lineThickness = Math.max(radius * 0.005, 0.008);
    const cyl = new THREE.CylinderGeometry(lineThickness, lineThickness, 1, 8, 1);
    for (let s = 0; s < meta.lines.length; s++) {
      const m = new THREE.Mesh(cyl, new THREE.MeshBasicMaterial({ color: 0xffffff }));
      lineGroup.add(m);
      lineMeshes.push(m);
    }
    scene.add(lineGroup);
    const S = meta.lines.length;
    const lineColor = new THREE.Color();

    // the camera (issue 14): each target's sight line (bluish green clear, vermillion
    // blocked), the field of view as a frustum reaching the first target's depth, and a
    // second view rendered from the camera's pose with its field of view. What only the
    // 3-D view shows (the sight lines, the frustum, the follower's tool frame) is on layer 1,
    // which the camera view does not render.
    const cam = meta.camera ? cameraParts(meta, A, scene, lineThickness) : null;

    // ------------------------------------------------------------------ per frame
    // the 3-D view also draws what the camera view leaves out: the frames, paths, rods and
    // labels (drawn at or through the camera, they would only cover its picture)
    camera.layers.enable(1);
    for (const g of [frames, paths, lineGroup, labels]) g.traverse((o) => o.layers.set(1));
    const hud = {
      time: document.getElementById("hud-time"),
      error: document.getElementById("hud-error"),
      clearance: document.getElementById("hud-clearance"),
    };
    let current = -1;
    function setFrame(i) {
      i = Math.max(0, Math.min(F - 1, Math.round(i)));
      current = i;
      for (const r of Object.values(robots)) {
        if (!r.data) continue;
        for (let k = 0; k < r.K; k++) placeSegment(r.meshes[k], r.data, (i * r.K + k) * 6, false);
      }
      for (const o of obstacles) if (o.data) setPose(o.group, o.data, i);
      const ref = A.reference_pose;
      const fol = A.follower_pose;
      if (ref) {
        setPose(refFrame, ref, i);
        refMarker.position.set(ref[7 * i], ref[7 * i + 1], ref[7 * i + 2]);
      }
      if (fol) setPose(folFrame, fol, i);
      if (pathLines.follower) pathLines.follower.geometry.setDrawRange(0, i + 1);
      if (S) {
        const d = A.line_distance;
        const show = 2 * meta.rho0;
        for (let s = 0; s < S; s++) {
          const dist = d[i * S + s];
          const m = lineMeshes[s];
          if (!(dist < show)) {
            m.visible = false;
            continue;
          }
          tmpA.set(...A.line_robot.subarray((i * S + s) * 3, (i * S + s) * 3 + 3));
          tmpB.set(...A.line_obstacle.subarray((i * S + s) * 3, (i * S + s) * 3 + 3));
          m.position.copy(tmpA).add(tmpB).multiplyScalar(0.5);
          tmpD.copy(tmpB).sub(tmpA);
          const len = tmpD.length();
          m.visible = len > 1e-6;
          if (m.visible) {
            m.quaternion.setFromUnitVectors(Y, tmpD.multiplyScalar(1 / len));
            m.scale.set(1, len, 1);
          }
          m.material.color.copy(distanceColor(stops, dist, meta.rho0, lineColor));
        }
      }
      if (cam) cam.setFrame(i);
      const t = A.t[i];
      hud.time.textContent = t.toFixed(2) + " s";
      if (hud.error && A.error_norm) hud.error.textContent = (1000 * A.error_norm[i]).toFixed(1) + " mm";
      if (hud.clearance && A.min_clearance) {
        hud.clearance.textContent = (1000 * A.min_clearance[i]).toFixed(0) + " mm";
        hud.clearance.classList.toggle("alarm", A.min_clearance[i] <= 0);
      }
      slider.value = String(i);
      timeLabel.textContent = t.toFixed(2) + " / " + A.t[F - 1].toFixed(2) + " s";
      requestRender();
    }

    // ------------------------------------------------------------------ camera views
    function fitDistance(halfW, halfH) {
      // distance at which a (2 halfW) x (2 halfH) rectangle fills the view, with a margin
      const tan = Math.tan((camera.fov * Math.PI) / 360);
      return (1.4 * Math.max(halfH, halfW / camera.aspect) + 0.1) / tan;
    }
    function view(name) {
      let dist = radius * 2.3;
      controls.target.copy(center);
      camera.up.set(0, 0, 1);
      let dir;
      const size = hi.clone().sub(lo).multiplyScalar(0.5);
      if (name === "top" || (name === "iso" && meta.planar)) {
        camera.up.set(0, 1, 0);
        dir = new THREE.Vector3(0, 0, 1);
        dist = fitDistance(size.x, size.y) + size.z;
      } else if (name === "front") {
        dir = new THREE.Vector3(0, -1, 0);
        dist = fitDistance(size.x, size.z) + size.y;
      } else if (name === "side") {
        dir = new THREE.Vector3(1, 0, 0);
        dist = fitDistance(size.y, size.z) + size.x;
      } else dir = new THREE.Vector3(1.3, -1.7, 1.0).normalize();
      camera.position.copy(center).addScaledVector(dir, dist);
      camera.lookAt(center);
      controls.update();
      requestRender();
    }

    // ------------------------------------------------------------------ rendering
    let renderQueued = false;
    function render() {
      renderQueued = false;
      renderer.render(scene, camera);
      if (cam) cam.render();
    }
    function requestRender() {
      if (!renderQueued) {
        renderQueued = true;
        requestAnimationFrame(render);
      }
    }
    // The view as tall as the window allows with its controls still above the fold
    // (between 340 and 640 px); the page's CSS height stands without a replay.
    function fitHeight() {
      const controlsBox = container.querySelector(".controls");
      const top = canvasHolder.getBoundingClientRect().top + window.scrollY;
      const free = window.innerHeight - top - (controlsBox ? controlsBox.offsetHeight : 0) - 12;
      canvasHolder.style.height = Math.round(Math.max(340, Math.min(640, free))) + "px";
    }
    function resize() {
      const w = Math.max(canvasHolder.clientWidth, 100);
      const h = Math.max(canvasHolder.clientHeight, 100);
      renderer.setSize(w, h, false);
      renderer.domElement.style.width = "100%";
      renderer.domElement.style.height = "100%";
      camera.aspect = w / h;
      camera.updateProjectionMatrix();
      requestRender();
    }
    controls.addEventListener("change", requestRender);
    if (typeof ResizeObserver !== "undefined") {
      new ResizeObserver(resize).observe(canvasHolder);
      if (cam) new ResizeObserver(() => {
        cam.resize();
        requestRender();
      }).observe(cam.holder);
    }
    window.addEventListener("resize", () => {
      fitHeight();
      resize();
    });
    window.addEventListener("beforeprint", render);  // a fresh picture for the printout

    // ------------------------------------------------------------------ controls
    const slider = document.getElementById("time-slider");
    const timeLabel = document.getElementById("time-label");
    const playButton = document.getElementById("play");
    const speedSelect = document.getElementById("speed");
    slider.max = String(F - 1);
    for (const s of SPEEDS) {
      const opt = document.createElement("option");
      opt.value = String(s);
      opt.textContent = s + "\u00d7";
      if (s === 1) opt.selected = true;
      speedSelect.appendChild(opt);
    }
    let playing = false;
    let simTime = 0;
    let lastWall = 0;
    function frameAt(time) {
      // last frame whose time is <= time (binary search)
      let a = 0;
      let b = F - 1;
      while (a < b) {
        const m = (a + b + 1) >> 1;
        if (A.t[m] <= time) a = m;
        else b = m - 1;
      }
      return a;
    }
    function tick(now) {
      if (!playing) return;
      const dt = Math.min((now - lastWall) / 1000, 0.25);
      lastWall = now;
      simTime += dt * Number(speedSelect.value);
      if (simTime >= A.t[F - 1]) {
        if (document.getElementById("loop").checked) simTime = A.t[0];
        else {
          simTime = A.t[F - 1];
          setPlaying(false);
        }
      }
      setFrame(frameAt(simTime));
      if (playing) requestAnimationFrame(tick);
    }
    function setPlaying(on) {
      playing = on;
      playButton.textContent = on ? "\u275a\u275a Pause" : "\u25b6 Play";
      playButton.setAttribute("aria-pressed", on ? "true" : "false");
      if (on) {
        if (current >= F - 1) setFrame(0);
        simTime = A.t[Math.max(current, 0)];
        lastWall = performance.now();
        requestAnimationFrame(tick);
      }
    }
    playButton.addEventListener("click", () => setPlaying(!playing));
    slider.addEventListener("input", () => {
      setFrame(Number(slider.value));
      simTime = A.t[current];
    });
    document.addEventListener("keydown", (ev) => {
      if (ev.target && ["INPUT", "SELECT", "TEXTAREA"].includes(ev.target.tagName) &&
          ev.target.type !== "range") return;
      if (ev.code === "Space") {
        ev.preventDefault();
        setPlaying(!playing);
      } else if (ev.code === "ArrowRight" || ev.code === "ArrowLeft") {
        if (ev.target === slider) return;
        setFrame(current + (ev.code === "ArrowRight" ? 1 : -1));
      }
    });
    for (const btn of document.querySelectorAll("[data-view]")) {
      btn.addEventListener("click", () => view(btn.dataset.view));
    }
    const toggles = {
      paths, lines: lineGroup, frames, leader: robots.leader && robots.leader.group,
      camera: cam && cam.group,
    };
    for (const box of document.querySelectorAll("[data-toggle]")) {
      const obj = toggles[box.dataset.toggle];
      if (!obj) {
        box.closest("label").hidden = true;
        continue;
      }
      box.addEventListener("change", () => {
        obj.visible = box.checked;
        requestRender();
      });
    }
    const wallsBox = document.querySelector("[data-toggle-walls]");
    if (wallsBox) {
      wallsBox.addEventListener("change", () => {
        for (const o of obstacles) o.group.visible = wallsBox.checked;
        requestRender();
      });
    }

    fitHeight();
    resize();
    view("iso");
    setFrame(0);
    render();
    document.body.dataset.replay = "ready";
    const projected = new THREE.Vector3();
    // Where a point of the scene is drawn, in the page's client coordinates (tests use it).
    function onScreen(x, y, z) {
      projected.set(x, y, z).project(camera);
      const box = renderer.domElement.getBoundingClientRect();
      return {
        x: box.left + ((projected.x + 1) / 2) * box.width,
        y: box.top + ((1 - projected.y) / 2) * box.height,
        inFront: projected.z < 1,
      };
    }
    window.escortReplay = {
      frames: F,
      setFrame: (i) => {
        setFrame(i);
        render();
      },
      get frame() {
        return current;
      },
      play: () => setPlaying(true),
      pause: () => setPlaying(false),
      // the follower's tool point at frame i, on the screen
      toolOnScreen: (i) => {
        const fol = A.follower_pose;
        const k = 7 * Math.max(0, Math.min(F - 1, i));
        return fol ? onScreen(fol[k], fol[k + 1], fol[k + 2]) : null;
      },
      view,
      renderer,
      // the camera view (null without a [camera]): its renderer, and a digest of its pixels
      cameraView: cam ? {
        renderer: cam.renderer,
        signature: () => {
          render();
          return cam.signature();
        },
        clear: (i) => cam.clearAt(i),
      } : null,
      threeRevision: THREE.REVISION,
    };
    if (cam) cam.resize();
  }

  // The camera's sight lines, frustum and view (see build()).
  function cameraParts(meta, A, scene, thickness) {
    const info = meta.camera;
    const N = info.targets;
    const F = meta.frames;
    const clearColor = new THREE.Color(meta.colors.sight_clear);
    const blockedColor = new THREE.Color(meta.colors.sight_blocked);
    const group = new THREE.Group();
    group.name = "camera";
    const Y = new THREE.Vector3(0, 1, 0);
    const a = new THREE.Vector3();
    const b = new THREE.Vector3();
    const d = new THREE.Vector3();
    const rod = new THREE.CylinderGeometry(thickness * 1.6, thickness * 1.6, 1, 8, 1);
    const sights = [];
    const marks = [];  // each target, a dot both views show (the camera view's aim point)
    const dot = new THREE.SphereGeometry(thickness * 2.2, 12, 8);
    for (let k = 0; k < N; k++) {
      const m = new THREE.Mesh(rod, new THREE.MeshBasicMaterial({ color: clearColor }));
      group.add(m);
      sights.push(m);
      const mark = new THREE.Mesh(dot, new THREE.MeshBasicMaterial({ color: clearColor }));
      marks.push(mark);
    }
    // the frustum at depth 1 (scaled to the target's depth): apex, four corners, the rim
    const th = Math.tan((info.horizontal_fov_deg * Math.PI) / 360);
    const tv = Math.tan((info.vertical_fov_deg * Math.PI) / 360);
    const c = [[th, tv, 1], [-th, tv, 1], [-th, -tv, 1], [th, -tv, 1]];
    const pts = [];
    for (let k = 0; k < 4; k++) pts.push(0, 0, 0, ...c[k], ...c[k], ...c[(k + 1) % 4]);
    const fg = new THREE.BufferGeometry();
    fg.setAttribute("position", new THREE.BufferAttribute(new Float32Array(pts), 3));
    const frustum = new THREE.LineSegments(fg, new THREE.LineBasicMaterial({
      color: clearColor, transparent: true, opacity: 0.8 }));
    group.add(frustum);
    group.traverse((o) => o.layers.set(1));
    for (const mark of marks) group.add(mark);  // on layer 0: the camera view shows them
    scene.add(group);

    // the view from the camera: three.js cameras look along -z with y up, the camera frame
    // looks along z with y down (image rows): R_three = R_camera Rot_x(pi)
    const holder = document.getElementById("camera-view");
    const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    holder.appendChild(renderer.domElement);
    const view = new THREE.PerspectiveCamera(info.vertical_fov_deg, th / tv,
      Math.max(info.near, 0.01), info.far);
    const flip = new THREE.Quaternion(1, 0, 0, 0);
    const q = new THREE.Quaternion();
    const readout = document.getElementById("hud-view");
    const tag = document.getElementById("camera-view-state");

    function clearAt(i) {
      for (let k = 0; k < N; k++) if (!(A.sight_clear[i * N + k] > 0.5)) return false;
      return true;
    }
    function setFrame(i) {
      const p = A.camera_pose;
      const o = 7 * i;
      a.set(p[o], p[o + 1], p[o + 2]);
      q.set(p[o + 3], p[o + 4], p[o + 5], p[o + 6]);
      frustum.position.copy(a);
      frustum.quaternion.copy(q);
      view.position.copy(a);
      view.quaternion.copy(q).multiply(flip);
      let depth = info.far;
      for (let k = 0; k < N; k++) {
        const m = sights[k];
        b.set(...A.target_position.subarray((i * N + k) * 3, (i * N + k) * 3 + 3));
        m.position.copy(a).add(b).multiplyScalar(0.5);
        d.copy(b).sub(a);
        const len = d.length();
        if (k === 0) depth = Math.min(info.far, Math.max(len, info.near));
        m.visible = len > 1e-6;
        if (m.visible) {
          m.quaternion.setFromUnitVectors(Y, d.multiplyScalar(1 / len));
          m.scale.set(1, len, 1);
        }
        const color = A.sight_clear[i * N + k] > 0.5 ? clearColor : blockedColor;
        m.material.color.copy(color);
        marks[k].position.copy(b);
        marks[k].material.color.copy(color);
      }
      frustum.scale.set(depth, depth, depth);
      const clear = clearAt(i);
      frustum.material.color.copy(clear ? clearColor : blockedColor);
      const mm = 1000 * Math.min(...A.sight_clearance.subarray(i * N, i * N + N));
      const text = clear ? "clear" + (mm < 999e3 ? " (" + mm.toFixed(0) + " mm)" : "") : "blocked";
      for (const el of [readout, tag]) {
        if (!el) continue;
        el.textContent = text;
        el.classList.toggle("alarm", !clear);
      }
    }
    function resize() {
      const w = Math.max(holder.clientWidth, 80);
      const h = Math.max(Math.round(w * tv / th), 60);
      holder.style.height = h + "px";
      renderer.setSize(w, h, false);
      renderer.domElement.style.width = "100%";
      renderer.domElement.style.height = "100%";
    }
    function render() {
      renderer.render(scene, view);
    }
    // a digest of the camera view's pixels: their mean and how many differ from the
    // background (tests watch it change as the replay plays)
    function signature() {
      const gl = renderer.getContext();
      const w = gl.drawingBufferWidth;
      const h = gl.drawingBufferHeight;
      const px = new Uint8Array(w * h * 4);
      gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
      const hex = scene.background.getHex();  // sRGB, as drawn
      const br = (hex >> 16) & 255;
      const bgg = (hex >> 8) & 255;
      const bb = hex & 255;
      let sum = 0;
      let busy = 0;
      for (let k = 0; k < px.length; k += 4) {
        sum += px[k] + px[k + 1] + px[k + 2];
        if (Math.abs(px[k] - br) + Math.abs(px[k + 1] - bgg) + Math.abs(px[k + 2] - bb) > 30) busy++;
      }
      return { width: w, height: h, mean: sum / (3 * w * h), busy: busy / (w * h) };
    }
    return { group, holder, renderer, setFrame, resize, render, signature, clearAt, frames: F };
  }

  function triad(size, strength) {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(new Float32Array([
      0, 0, 0, size, 0, 0, 0, 0, 0, 0, size, 0, 0, 0, 0, 0, 0, size]), 3));
    const c = strength;
    const w = 1 - strength;
    g.setAttribute("color", new THREE.BufferAttribute(new Float32Array([
      1, w, w, 1, w, w, w, 0.75 * c + w, w, w, 0.75 * c + w, w, w, w, 1, w, w, 1]), 3));
    return new THREE.LineSegments(g, new THREE.LineBasicMaterial({ vertexColors: true }));
  }

  function setPose(obj, data, i) {
    const b = 7 * i;
    obj.position.set(data[b], data[b + 1], data[b + 2]);
    obj.quaternion.set(data[b + 3], data[b + 4], data[b + 5], data[b + 6]);
  }

  function renderItem(item, A, solid, planeMat, edgeMat, center, radius, planar) {
    let mesh = null;
    const Z = new THREE.Vector3(0, 0, 1);
    const Y = new THREE.Vector3(0, 1, 0);
    switch (item.type) {
      case "sphere":
        mesh = new THREE.Mesh(new THREE.SphereGeometry(item.radius, 32, 20), solid);
        break;
      case "ellipsoid":
        mesh = new THREE.Mesh(new THREE.SphereGeometry(1, 32, 20), solid);
        mesh.scale.set(...item.radii);
        break;
      case "box":
        mesh = new THREE.Mesh(new THREE.BoxGeometry(...item.size), solid);
        mesh.add(new THREE.LineSegments(new THREE.EdgesGeometry(mesh.geometry), edgeMat));
        break;
      case "cylinder": {
        mesh = new THREE.Mesh(new THREE.CylinderGeometry(item.radius, item.radius, item.length, 32), solid);
        const wrap = new THREE.Group();
        mesh.quaternion.setFromUnitVectors(Y, Z);
        wrap.add(mesh);
        mesh = wrap;
        break;
      }
      case "capsule": {
        const p0 = new THREE.Vector3(...item.p0);
        const p1 = new THREE.Vector3(...item.p1);
        const d = p1.clone().sub(p0);
        const len = d.length();
        const m = new THREE.Mesh(new THREE.CapsuleGeometry(item.radius, Math.max(len, 1e-4), 6, 18), solid);
        m.position.copy(p0).add(p1).multiplyScalar(0.5);
        if (len > 1e-9) m.quaternion.setFromUnitVectors(Y, d.normalize());
        const wrap = new THREE.Group();
        wrap.add(m);
        return wrap;
      }
      case "plane": {
        const n = new THREE.Vector3(...item.normal).normalize();
        const size = radius * 2.4;
        if (planar) {
          // a planar half-space: a slab on its solid side, as thick as the planar shapes
          const depth = Math.max(radius * 0.15, 0.1);
          const slab = new THREE.Mesh(new THREE.BoxGeometry(depth, size, 0.12), solid);
          const tangent = new THREE.Vector3(-n.y, n.x, 0);  // n x tangent = z: right-handed
          slab.quaternion.setFromRotationMatrix(new THREE.Matrix4().makeBasis(n, tangent, Z));
          const c = center.clone().addScaledVector(n, item.offset - n.dot(center));
          c.z = 0;
          slab.position.copy(c).addScaledVector(n, -depth / 2);
          slab.add(new THREE.LineSegments(new THREE.EdgesGeometry(slab.geometry), edgeMat));
          return slab;
        }
        const m = new THREE.Mesh(new THREE.PlaneGeometry(size, size), planeMat);
        m.quaternion.setFromUnitVectors(Z, n);
        // the point of the boundary plane nearest to the scene centre
        const c = center.clone().addScaledVector(n, item.offset - n.dot(center));
        m.position.copy(c);
        m.add(new THREE.LineSegments(new THREE.EdgesGeometry(m.geometry), edgeMat));
        m.renderOrder = 2;
        return m;
      }
      case "mesh": {
        const g = new THREE.BufferGeometry();
        g.setAttribute("position", new THREE.BufferAttribute(A[item.mesh + "_v"], 3));
        g.setIndex(new THREE.BufferAttribute(A[item.mesh + "_f"], 1));
        g.computeVertexNormals();
        mesh = new THREE.Mesh(g, solid);
        break;
      }
      default:
        return null;
    }
    mesh.position.add(new THREE.Vector3(...item.center));
    const q = new THREE.Quaternion(...item.quat);
    mesh.quaternion.premultiply(q);
    return mesh;
  }

  async function main() {
    let meta;
    try {
      meta = JSON.parse(document.getElementById("escort-meta").textContent);
    } catch (e) {
      fail("The replay data is damaged.", e);
      return;
    }
    if (typeof THREE === "undefined") {
      fail("three.js is missing from this page.", new Error("THREE undefined"));
      return;
    }
    const probe = document.createElement("canvas");
    if (!(probe.getContext("webgl2") || probe.getContext("webgl"))) {
      fail("This browser has no WebGL: the 3-D replay cannot be shown (the figures below can).");
      return;
    }
    try {
      const packed = base64Bytes(document.getElementById("escort-frames").textContent);
      const buffer = unshuffle(await inflate(packed));
      build(meta, arrays(meta, buffer));
      document.getElementById("viewer-status").hidden = true;
    } catch (e) {
      fail("The 3-D replay could not start: " + e.message, e);
    }
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", main);
  else main();
})();
