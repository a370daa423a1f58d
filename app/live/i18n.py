"""Labels of the live lab in Brazilian Portuguese and English (the student picks; pt-BR first)."""

from __future__ import annotations

LANGS = {"pt": "Português (BR)", "en": "English"}

_T: dict[str, tuple[str, str]] = {
    # key: (pt-BR, en)
    "title": ("Maglev Lab — levitação magnética digital", "Maglev Lab — digital magnetic levitation"),
    "language": ("Idioma / Language", "Language / Idioma"),
    "tab_lab": ("Laboratório", "Lab"),
    "tab_controller": ("Controlador", "Controller"),
    "tab_reference": ("Referência", "Reference"),
    "tab_disturbance": ("Perturbações", "Disturbances"),
    "tab_plots": ("Gráficos", "Plots"),
    "tab_design": ("Projeto", "Design"),
    "preset": ("Experimento (preset)", "Experiment (preset)"),
    "time": ("Tempo", "Time"),
    "run": ("Rodar", "Run"),
    "pause": ("Pausar", "Pause"),
    "step": ("Passo", "Step"),
    "reset": ("Reiniciar", "Reset"),
    "step_hint": ("Passo: avança um período de amostragem 1/f0 (e pausa)",
                  "Step: advances one sampling period 1/f0 (and pauses)"),
    "time_scale": ("Escala de tempo (câmera lenta → tempo real)", "Time scale (slow motion → real time)"),
    "sampling": ("Amostragem e limites", "Sampling and limits"),
    "f0": ("Taxa de amostragem f0 [Hz]", "Sampling rate f0 [Hz]"),
    "v_max": ("Limite de tensão v_max [V]", "Voltage limit v_max [V]"),
    "ref_kind": ("Forma da referência", "Reference profile"),
    "ref_mean": ("Valor médio [mm]", "Mean [mm]"),
    "ref_amplitude": ("Amplitude [mm]", "Amplitude [mm]"),
    "ref_mean_a": ("Valor médio [A]", "Mean [A]"),
    "ref_amplitude_a": ("Amplitude [A]", "Amplitude [A]"),
    "ref_mean_dev": ("Valor médio (desvio do ponto de operação) [mm]", "Mean (deviation from the operating point) [mm]"),
    "ref_step_time": ("Instante do degrau [s]", "Step time [s]"),
    "ref_regulation": ("Este controlador regula a posição em y0 = {y0} mm: não segue uma referência. "
                       "Use as perturbações (vibração da base, massa).",
                       "This controller regulates the position at y0 = {y0} mm: it follows no reference. "
                       "Use the disturbances (base vibration, mass)."),
    "ref_frequency": ("Frequência [Hz]", "Frequency [Hz]"),
    "pulse_force": ("Força do toque [mN] (+ para baixo)", "Poke force [mN] (+ downwards)"),
    "pulse_duration": ("Duração do toque [ms]", "Poke length [ms]"),
    "poke": ("Cutucar a esfera", "Poke the sphere"),
    "vib_amp": ("Vibração da base [mN]", "Base vibration [mN]"),
    "vib_freq": ("Frequência da vibração [Hz]", "Vibration frequency [Hz]"),
    "mass_factor": ("Massa real / massa de projeto", "True mass / design mass"),
    "noise_x": ("Ruído do sensor de posição [mm]", "Position sensor noise [mm]"),
    "noise_i": ("Ruído do sensor de corrente [mA]", "Current sensor noise [mA]"),
    "inner": ("Malha interna (corrente, PID)", "Inner loop (current, PID)"),
    "outer": ("Malha externa (posição)", "Outer loop (position)"),
    "inner_ts": ("Tempo de acomodação interno [ms]", "Inner settling time [ms]"),
    "inner_bw": ("Banda interna f_b [Hz]", "Inner bandwidth f_b [Hz]"),
    "outer_kind": ("Controlador externo", "Outer controller"),
    "outer_ts": ("Tempo de acomodação externo [ms]", "Outer settling time [ms]"),
    "outer_os": ("Sobressinal (PD) [%]", "Overshoot (PD) [%]"),
    "manual_gains": ("Ganhos manuais (Kp, Ti, Td)", "Manual gains (Kp, Ti, Td)"),
    "designed_gains": ("Voltar aos ganhos projetados", "Back to the designed gains"),
    "sf": ("Realimentação de estados", "State feedback"),
    "sf_ts": ("Tempo de acomodação t_a [s]", "Settling time t_a [s]"),
    "sf_design": ("Projeto", "Design"),
    "obs_on": ("Observador de Luenberger", "Luenberger observer"),
    "obs_factor": ("t_obs / t_a", "t_obs / t_a"),
    "fuzzy": ("Fuzzy TS (LMI)", "TS fuzzy (LMI)"),
    "gamma": ("Atenuação γ", "Attenuation γ"),
    "beta": ("Limite de ganho β", "Gain bound β"),
    "sigma": ("σ (X > σ I)", "σ (X > σ I)"),
    "theorem": ("Teorema", "Theorem"),
    "fuzzy_gains": ("Ganhos", "Gains"),
    "export": ("Exportar", "Export"),
    "export_seconds": ("Últimos segundos", "Last seconds"),
    "export_csv": ("Baixar CSV", "Download CSV"),
    "export_json": ("Baixar JSON", "Download JSON"),
    "plot_x": ("Posição x e referência x_ref [mm]", "Position x and reference x_ref [mm]"),
    "plot_i": ("Corrente i e i_ref [A]", "Current i and i_ref [A]"),
    "plot_v": ("Tensão v e limites [V]", "Voltage v and limits [V]"),
    "plot_u": ("Sinal de controle u", "Control signal u"),
    "spectrum_signal": ("Espectro do sinal", "Spectrum of signal"),
    "spectrum": ("Espectro de amplitude [dB] (últimos 2 s)", "Amplitude spectrum [dB] (last 2 s)"),
    "bode": ("Bode da malha (ganhos atuais) [dB]", "Loop Bode (current gains) [dB]"),
    "poles": ("Polos de malha fechada", "Closed-loop poles"),
    "step_figures": ("Resposta ao degrau", "Step response"),
    "full": ("O laboratório está cheio ({n} sessões). Tente mais tarde.",
             "The lab is full ({n} sessions). Try again later."),
    "full_browser": ("Este navegador já tem {n} laboratórios abertos. Feche uma aba e recarregue esta página.",
                     "This browser has {n} labs open already. Close a tab and reload this page."),
    "full_address": ("Este endereço já tem {n} laboratórios abertos. Feche uma aba e recarregue esta página.",
                     "This address has {n} labs open already. Close a tab and reload this page."),
    "not_issued": ("Este endereço de laboratório não é válido aqui. Abra o laboratório pela página inicial.",
                   "This lab address is not valid here. Open the lab from the home page."),
    "status": ("Estado", "Status"),
    "tracking": ("seguindo a referência", "tracking"),
    "saturated": ("tensão saturada", "saturated"),
    "on_coil": ("presa na bobina", "on the coil"),
    "fell": ("caiu", "fell"),
    "diverged": ("divergiu — aperte Reiniciar", "diverged — press Reset"),
    "paused": ("pausado", "paused"),
    "sf_poles": ("Polos de K [1/s] (vazio: de t_a)", "Poles of K [1/s] (empty: from t_a)"),
    "obs_poles": ("Polos de L [1/s] (vazio: de t_obs)", "Poles of L [1/s] (empty: from t_obs)"),
    "poles_bad": ("escreva números reais separados por vírgula, ex.: -12, -15, -20",
                  "write real numbers separated by commas, e.g. -12, -15, -20"),
    "idle_paused": ("pausado por inatividade — aperte Rodar", "paused for inactivity — press Run"),
    "cpu_limited": ("⏱ {pct} do tempo escolhido: estes ajustes pedem mais CPU do que uma sessão pode usar",
                    "⏱ {pct} of the chosen speed: these settings need more CPU than one session may use"),
    "problem": ("Valor recusado", "Value refused"),
    "coil": ("bobina", "coil"),
    "ref_marker": ("referência", "reference"),
    "eq_marker": ("equilíbrio de projeto", "design equilibrium"),
    "floor": ("fim de curso", "end of travel"),
    "design_wait": ("calculando o projeto…", "computing the design…"),
    "design_failed": ("projeto indisponível", "design unavailable"),
    "nyquist": ("Nyquist do controlador f0/2", "controller Nyquist f0/2"),
}


def t(key: str, lang: str, **fmt) -> str:
    pt, en = _T.get(key, (key, key))
    text = en if lang == "en" else pt
    return text.format(**fmt) if fmt else text


def lang_from_header(accept_language: str | None) -> str:
    """'pt' unless the browser prefers English (Brazilian classrooms first)."""
    if not accept_language:
        return "pt"
    first = accept_language.split(",")[0].strip().lower()
    return "en" if first.startswith("en") else "pt"
